//! `thalweg serve`: an HTTP planner with a map page, on axum + tokio (cargo feature `serve`).
//!
//! The sources (DEM files, folders, VRTs, COG URLs, or the embedded demo terrain) are fixed when the server
//! starts; clients never name files. Each source is prepared once (workspace, valley map,
//! shaded relief) and larger areas are cropped into workspaces kept in a small LRU
//! ([`workspace`]), so a re-plan in a loaded area is a search, not a rebuild.
//!
//! | path | what |
//! |---|---|
//! | `GET /` | the map page (MapLibre GL JS, vendored, embedded in the binary) |
//! | `GET /api/status` | sources, planners, limits, counters |
//! | `GET /api/openapi.json` | the OpenAPI 3 description of the API |
//! | `POST /api/plan` | plan a route → the GeoJSON of `thalweg plan -o r.geojson` |
//! | `GET /api/routes/{id}/{format}` | a planned route as `geojson`, `kml`, `gpx`, `csv`, `plan` |
//! | `GET /api/routes/{id}/profile` | its elevation profile (terrain, altitude, clearance) |
//! | `POST /api/profile` | the terrain profile of any polyline |
//! | `GET /api/valleys?bbox=S,W,N,E` | valley points in a box, GeoJSON |
//! | `GET /api/thalwegs?bbox=S,W,N,E` | vectorised thalwegs in a box, GeoJSON MultiLineStrings |
//! | `GET /tiles/{hillshade,terrain}/{z}/{x}/{y}.png` | Web Mercator XYZ tiles from the DEM |
//!
//! Safety: loopback bind by default, a request body limit, a per-client token-bucket rate
//! limit, a bounded number of concurrent plans with a bounded queue (beyond it: 503 with
//! `Retry-After`), per-plan time and node (memory) budgets, graceful shutdown on SIGINT/SIGTERM.
//! Planning runs on tokio's blocking pool. Bad input is a 4xx naming the problem; a plan that
//! finds no route is a 422 with a "no route" body; user input never causes a 500.

mod api;
mod limits;
pub mod openapi;
mod tiles;
mod web;
pub mod workspace;

pub use workspace::SourceSpec;

use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Instant;

use axum::Router;
use axum::extract::DefaultBodyLimit;
use axum::routing::{get, post};

use crate::progress::Progress;

/// Limits every request is held to. The defaults suit one user on a laptop.
#[derive(Debug, Clone, PartialEq)]
pub struct Limits {
    /// Plans run at the same time (default: the number of cores).
    pub plan_slots: usize,
    /// Plans waiting for a slot; one more is refused with 503 and `Retry-After`.
    pub plan_queue: usize,
    /// Wall-time budget of one plan (s); requests may ask for less, never more.
    pub max_plan_time_s: f64,
    /// Node-expansion budget of one plan (bounds the search's memory); requests may ask for less.
    pub max_expansions: usize,
    /// Largest request body (bytes).
    pub max_body_bytes: usize,
    /// Largest workspace built for a plan (cells); larger areas are refused.
    pub max_workspace_cells: usize,
    /// Prepared workspaces kept besides each source's own.
    pub workspace_cache: usize,
    /// Bytes of rendered tiles kept.
    pub tile_cache_bytes: usize,
    /// Planned routes kept for export and profile requests.
    pub route_store: usize,
    /// Sustained requests per second per client address (`0` disables the rate limit).
    pub rate_per_s: f64,
    /// Burst of requests a client may make above the sustained rate.
    pub rate_burst: f64,
    /// Most via-points in one plan request.
    pub max_via: usize,
    /// Most vertices in one profile request.
    pub max_profile_vertices: usize,
    /// Most samples in one profile response.
    pub max_profile_samples: usize,
    /// Most valley points in one valleys response.
    pub max_valley_points: usize,
    /// Most threats in one plan request (each costs a masking field: ~0.1–0.2 s on a 1201²
    /// tile the first time, a lookup after).
    pub max_threats: usize,
    /// Bytes of masking fields each workspace keeps for later plans with the same threats.
    pub masking_cache_bytes: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            plan_slots: std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(2),
            plan_queue: 32,
            max_plan_time_s: 30.0,
            max_expansions: 5_000_000,
            max_body_bytes: 256 * 1024,
            max_workspace_cells: 6_000_000,
            workspace_cache: 4,
            tile_cache_bytes: 64 << 20,
            route_store: 64,
            rate_per_s: 30.0,
            rate_burst: 120.0,
            max_via: 32,
            max_profile_vertices: 10_000,
            max_profile_samples: 20_000,
            max_valley_points: 200_000,
            max_threats: 16,
            masking_cache_bytes: 256 << 20,
        }
    }
}

impl Limits {
    /// Checks that every limit is usable.
    pub fn validate(&self) -> Result<(), ServeError> {
        let bad = |m: &str| Err(ServeError::Config(m.to_string()));
        if self.plan_slots == 0 {
            return bad("plan slots must be at least 1");
        }
        if !(self.max_plan_time_s.is_finite() && self.max_plan_time_s > 0.0) {
            return bad("the plan time budget must be a positive number of seconds");
        }
        if self.max_expansions == 0 || self.max_body_bytes == 0 || self.max_workspace_cells < 4 {
            return bad("the expansion, body and workspace limits must be positive");
        }
        let rate_ok = self.rate_per_s.is_finite() && self.rate_per_s >= 0.0;
        let burst_ok = self.rate_burst.is_finite() && self.rate_burst >= 1.0;
        if !(rate_ok && burst_ok) {
            return bad("the rate limit must be >= 0 per second with a burst >= 1");
        }
        Ok(())
    }
}

/// Server configuration.
#[derive(Debug, Clone)]
pub struct ServeConfig {
    /// The sources (no sources: the synthetic demo terrain).
    pub sources: Vec<SourceSpec>,
    /// Address to listen on (default `127.0.0.1:8080`; port 0 picks a free port).
    pub bind: SocketAddr,
    /// Request limits.
    pub limits: Limits,
    /// The valley detector of every workspace (default: the library default).
    pub valley: crate::valley::ValleyParams,
}

impl Default for ServeConfig {
    fn default() -> Self {
        Self {
            sources: Vec::new(),
            bind: SocketAddr::from(([127, 0, 0, 1], 8080)),
            limits: Limits::default(),
            valley: crate::valley::ValleyParams::default(),
        }
    }
}

/// Errors starting or running the server.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// A limit or option is unusable.
    #[error("invalid server configuration: {0}")]
    Config(String),
    /// A source could not be loaded or prepared.
    #[error("source {name}: {message}")]
    Source {
        /// The source (file name or `demo`).
        name: String,
        /// What went wrong.
        message: String,
    },
    /// Binding or serving failed.
    #[error("{0}")]
    Io(#[from] std::io::Error),
}

/// Shared state of a running server.
pub(crate) struct AppState {
    pub(crate) sources: workspace::Sources,
    pub(crate) limits: Limits,
    pub(crate) gate: limits::PlanGate,
    pub(crate) rate: limits::RateLimiter,
    pub(crate) tiles: tiles::TileCache,
    pub(crate) routes: api::RouteStore,
    pub(crate) started: Instant,
    pub(crate) counters: api::Counters,
}

/// Loads and prepares every source (blocking: reads files, builds workspaces and valley maps).
fn prepare(config: &ServeConfig, progress: &mut dyn Progress) -> Result<AppState, ServeError> {
    config.limits.validate()?;
    config
        .valley
        .validate()
        .map_err(|e| ServeError::Config(e.to_string()))?;
    let sources =
        workspace::Sources::load(&config.sources, &config.limits, &config.valley, progress)?;
    Ok(AppState {
        sources,
        gate: limits::PlanGate::new(config.limits.plan_slots, config.limits.plan_queue),
        rate: limits::RateLimiter::new(config.limits.rate_per_s, config.limits.rate_burst),
        tiles: tiles::TileCache::new(config.limits.tile_cache_bytes),
        routes: api::RouteStore::new(config.limits.route_store),
        limits: config.limits.clone(),
        started: Instant::now(),
        counters: api::Counters::default(),
    })
}

fn router(state: Arc<AppState>) -> Router {
    let body_limit = state.limits.max_body_bytes;
    let api = Router::new()
        .route("/api/status", get(api::status))
        .route("/api/openapi.json", get(openapi::spec))
        .route("/api/plan", post(api::plan))
        .route("/api/profile", post(api::profile))
        .route("/api/valleys", get(api::valleys))
        .route("/api/thalwegs", get(api::thalwegs))
        .route("/api/routes/{id}/{what}", get(api::route_output))
        .route_layer(axum::middleware::from_fn_with_state(
            state.clone(),
            limits::rate_limit,
        ));
    Router::new()
        .merge(api)
        .route("/tiles/{kind}/{z}/{x}/{y}", get(tiles::tile))
        .route("/", get(web::index))
        .route("/assets/{file}", get(web::asset))
        .route("/favicon.ico", get(web::favicon))
        .fallback(api::not_found)
        .layer(DefaultBodyLimit::max(body_limit))
        .with_state(state)
}

/// A server started by [`Server::start`], running on its own threads.
#[derive(Debug)]
pub struct Server {
    addr: SocketAddr,
    shutdown: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<Result<(), ServeError>>>,
}

impl Server {
    /// Prepares the sources, binds `config.bind` and serves on a new runtime in the background
    /// until [`Server::shutdown`] (or drop). Returns once the listener is bound.
    pub fn start(config: ServeConfig, progress: &mut dyn Progress) -> Result<Server, ServeError> {
        let state = Arc::new(prepare(&config, progress)?);
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()?;
        let listener = runtime.block_on(tokio::net::TcpListener::bind(config.bind))?;
        let addr = listener.local_addr()?;
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let thread = std::thread::Builder::new()
            .name("thalweg-serve".into())
            .spawn(move || {
                runtime.block_on(serve_on(listener, state, async {
                    let _ = rx.await;
                }))
            })?;
        Ok(Server {
            addr,
            shutdown: Some(tx),
            thread: Some(thread),
        })
    }

    /// The address the server listens on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Stops accepting connections, lets running requests finish, and waits for the server.
    pub fn shutdown(mut self) -> Result<(), ServeError> {
        self.stop()
    }

    fn stop(&mut self) -> Result<(), ServeError> {
        if let Some(tx) = self.shutdown.take() {
            let _ = tx.send(());
        }
        match self.thread.take() {
            Some(t) => t
                .join()
                .map_err(|_| ServeError::Config("the server thread panicked".into()))?,
            None => Ok(()),
        }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.stop();
    }
}

async fn serve_on(
    listener: tokio::net::TcpListener,
    state: Arc<AppState>,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<(), ServeError> {
    let app = router(state).into_make_service_with_connect_info::<SocketAddr>();
    axum::serve(listener, app)
        .with_graceful_shutdown(shutdown)
        .await?;
    Ok(())
}

/// Resolves on SIGINT (Ctrl-C) or SIGTERM.
async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = term => {},
    }
}

/// What [`run`] reports once the sources are ready and the listener is bound.
#[derive(Debug, Clone)]
pub struct Ready {
    /// The bound address.
    pub addr: SocketAddr,
    /// One line per source: name, size, cell size, valley points.
    pub sources: Vec<String>,
}

/// Prepares the sources, binds, calls `on_ready`, and serves until SIGINT/SIGTERM, then shuts
/// down gracefully (running requests finish). The CLI's `thalweg serve`.
pub fn run(
    config: ServeConfig,
    progress: &mut dyn Progress,
    on_ready: impl FnOnce(&Ready),
) -> Result<(), ServeError> {
    let state = Arc::new(prepare(&config, progress)?);
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    runtime.block_on(async move {
        let listener = tokio::net::TcpListener::bind(config.bind).await?;
        let ready = Ready {
            addr: listener.local_addr()?,
            sources: state.sources.describe(),
        };
        on_ready(&ready);
        serve_on(listener, state, shutdown_signal()).await
    })
}
