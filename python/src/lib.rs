//! `thalweg._thalweg`: the native half of the Python package. A thin layer over the `thalweg`
//! library (the same calls the CLI makes); the Python half (`thalweg/__init__.py`) turns the
//! raw buffers returned here into numpy arrays and adds pickling, pandas and Dask helpers.
//!
//! Rules kept here: the GIL is released for every call that reads, builds or plans; bad input is
//! a `ValueError` naming the problem, "no route" outcomes are `thalweg.NoRoute`, and nothing in
//! this module panics on user input (a panic inside the library would surface as a Python
//! `PanicException`, never a crash of the interpreter).

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use serde_json::Value;

use thalweg::dem::{self, Dem, DemFormat, OpenOptions};
use thalweg::export::{self, Format, GeoRoute};
use thalweg::grid::{Crs, GeoTransform, Grid, PixelIs};
use thalweg::metrics::Metrics;
use thalweg::plan::{Aircraft, Budget, Endpoint, ObjectiveKind, Problem, Route, registry};
use thalweg::progress::NoProgress;
use thalweg::terrain::synthetic::{self, SyntheticParams};
use thalweg::terrain::{Crop, NodataPolicy, Terrain, TerrainParams};
use thalweg::valley::{self, ValleyMap, ValleyParams};

create_exception!(
    _thalweg,
    NoRoute,
    PyException,
    "No route was found: the goal is unreachable, a search budget ran out, or a local planner got stuck. The message says which."
);

/// Bad input as a Python `ValueError`.
fn bad(msg: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(msg.to_string())
}

/// An error chain as one line (`outer: inner: ...`).
fn chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut src = e.source();
    while let Some(c) = src {
        let t = c.to_string();
        if !s.contains(&t) {
            s.push_str(": ");
            s.push_str(&t);
        }
        src = c.source();
    }
    s
}

/// Overlays the user's JSON object on the serialised defaults of `T`, then deserialises. Keys not
/// found at the top level are looked up one level down (so `sigma_m=40` reaches
/// `curvature.sigma_m`); a key found in several sub-objects is an error unless `prefer` names
/// the one to use.
fn overlay<T>(defaults: &T, user: &str, what: &str, prefer: Option<&str>) -> PyResult<T>
where
    T: serde::Serialize + serde::de::DeserializeOwned,
{
    let mut base = serde_json::to_value(defaults).map_err(bad)?;
    let user: Value =
        serde_json::from_str(user).map_err(|e| bad(format!("{what}: not valid JSON: {e}")))?;
    let Value::Object(user) = user else {
        return Err(bad(format!(
            "{what}: expected a mapping of names to values"
        )));
    };
    let Value::Object(obj) = &mut base else {
        return Err(bad(format!("{what}: internal: defaults are not an object")));
    };
    for (k, v) in user {
        if obj.contains_key(&k) {
            match (obj.get_mut(&k), v) {
                (Some(Value::Object(sub)), Value::Object(vs)) => {
                    for (sk, sv) in vs {
                        if !sub.contains_key(&sk) {
                            return Err(bad(format!("{what}: unknown parameter {k}.{sk}")));
                        }
                        sub.insert(sk, sv);
                    }
                }
                (_, v) => {
                    obj.insert(k, v);
                }
            }
            continue;
        }
        let holders: Vec<String> = obj
            .iter()
            .filter(|(_, sub)| sub.as_object().is_some_and(|s| s.contains_key(&k)))
            .map(|(name, _)| name.clone())
            .collect();
        let target = match holders.len() {
            0 => return Err(bad(format!("{what}: unknown parameter {k}"))),
            1 => holders[0].clone(),
            _ => match prefer.filter(|p| holders.iter().any(|h| h == p)) {
                Some(p) => p.to_string(),
                None => {
                    return Err(bad(format!(
                        "{what}: parameter {k} is ambiguous (it belongs to {}); pass it as {}={{\"{k}\": ...}}",
                        holders.join(", "),
                        holders[0]
                    )));
                }
            },
        };
        if let Some(Value::Object(sub)) = obj.get_mut(&target) {
            sub.insert(k, v);
        }
    }
    serde_json::from_value(base).map_err(|e| bad(format!("{what}: {e}")))
}

/// A prepared workspace: the metric terrain plus valley maps built on demand and kept.
struct WsInner {
    terrain: Terrain,
    valleys: Mutex<HashMap<String, Arc<ValleyMap>>>,
}

/// A metric workspace built from a DEM (or an array), shared by every plan made on it.
#[pyclass(frozen, module = "thalweg._thalweg")]
struct Workspace {
    inner: Arc<WsInner>,
}

impl Workspace {
    fn new(terrain: Terrain) -> Self {
        Self {
            inner: Arc::new(WsInner {
                terrain,
                valleys: Mutex::new(HashMap::new()),
            }),
        }
    }

    /// The valley map for `params_json` (built once per distinct parameter set).
    fn valley_map(&self, params_json: &str) -> PyResult<Arc<ValleyMap>> {
        let key = params_json.to_string();
        if let Some(v) = self.inner.valleys.lock().map_err(bad)?.get(&key) {
            return Ok(v.clone());
        }
        let params = valley_params(params_json)?;
        let map = valley::detect(&self.inner.terrain, &params, &mut NoProgress)
            .map_err(|e| bad(format!("detecting valleys: {}", chain(&e))))?;
        let map = Arc::new(map);
        self.inner
            .valleys
            .lock()
            .map_err(bad)?
            .insert(key, map.clone());
        Ok(map)
    }
}

fn valley_params(json: &str) -> PyResult<ValleyParams> {
    // The method decides which sub-struct an ambiguous flat key belongs to.
    let method = serde_json::from_str::<Value>(json)
        .ok()
        .and_then(|v| v.get("method").and_then(Value::as_str).map(str::to_string));
    let p: ValleyParams = overlay(
        &ValleyParams::default(),
        json,
        "valley parameters",
        method.as_deref(),
    )?;
    p.validate()
        .map_err(|e| bad(format!("valley parameters: {e}")))?;
    Ok(p)
}

fn terrain_params(
    bbox: Option<(f64, f64, f64, f64)>,
    cell_size: Option<f64>,
    max_fill_cells: Option<usize>,
) -> PyResult<TerrainParams> {
    let crop = bbox.map(|(south, west, north, east)| Crop::BBox {
        south,
        west,
        north,
        east,
    });
    if let Some(c) = &crop {
        c.validate().map_err(|e| bad(format!("bbox: {e}")))?;
    }
    let p = TerrainParams {
        cell_size_m: cell_size,
        crop,
        nodata: NodataPolicy {
            max_fill_cells: max_fill_cells.unwrap_or(NodataPolicy::default().max_fill_cells),
        },
    };
    p.validate().map_err(|e| bad(chain(&e)))?;
    Ok(p)
}

/// Opens DEM file(s) and builds the workspace (GIL released).
#[pyfunction]
#[pyo3(signature = (paths, crs=None, bbox=None, cell_size=None, max_fill_cells=None))]
fn open_workspace(
    py: Python<'_>,
    paths: Vec<PathBuf>,
    crs: Option<String>,
    bbox: Option<(f64, f64, f64, f64)>,
    cell_size: Option<f64>,
    max_fill_cells: Option<usize>,
) -> PyResult<Workspace> {
    let params = terrain_params(bbox, cell_size, max_fill_cells)?;
    let crs = crs
        .as_deref()
        .map(Crs::parse)
        .transpose()
        .map_err(|e| bad(format!("crs: {e}")))?;
    let path = match paths.as_slice() {
        [] => return Err(bad("no DEM source given")),
        [p] => p.clone(),
        _ => {
            return Err(bad(
                "several DEM sources in one workspace are not supported by this build; pass one file",
            ));
        }
    };
    let terrain = py.detach(move || -> Result<Terrain, String> {
        let dem = dem::open_with(
            &path,
            &OpenOptions {
                crs,
                ..OpenOptions::default()
            },
        )
        .map_err(|e| chain(&e))?;
        Terrain::from_dem(&dem, &params, &mut NoProgress)
            .map_err(|e| format!("{}: building the workspace: {}", path.display(), chain(&e)))
    });
    terrain.map(Workspace::new).map_err(bad)
}

/// Builds a workspace from raw float32 elevations (row 0 north), a GDAL-order transform and a
/// CRS (GIL released).
#[pyfunction]
#[pyo3(signature = (data, width, height, transform, crs, nodata=None, name=None, cell_size=None, bbox=None, max_fill_cells=None))]
#[allow(clippy::too_many_arguments)]
fn workspace_from_array(
    py: Python<'_>,
    data: &[u8],
    width: usize,
    height: usize,
    transform: [f64; 6],
    crs: String,
    nodata: Option<f64>,
    name: Option<String>,
    cell_size: Option<f64>,
    bbox: Option<(f64, f64, f64, f64)>,
    max_fill_cells: Option<usize>,
) -> PyResult<Workspace> {
    let params = terrain_params(bbox, cell_size, max_fill_cells)?;
    let n = width
        .checked_mul(height)
        .ok_or_else(|| bad("array shape overflows"))?;
    if width < 2 || height < 2 {
        return Err(bad(format!(
            "the array is {height} x {width}; a DEM needs at least 2 x 2 cells"
        )));
    }
    if data.len() != n * 4 {
        return Err(bad(format!(
            "the buffer holds {} bytes but {height} x {width} float32 cells need {}",
            data.len(),
            n * 4
        )));
    }
    if !transform.iter().all(|v| v.is_finite()) {
        return Err(bad("the transform must be finite"));
    }
    let crs = Crs::parse(&crs).map_err(|e| bad(format!("crs: {e}")))?;
    let mut values: Vec<f32> = data
        .chunks_exact(4)
        .map(|c| f32::from_ne_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    if let Some(nd) = nodata {
        for v in &mut values {
            if (*v as f64) == nd {
                *v = f32::NAN;
            }
        }
    }
    let elevation =
        Grid::from_vec(width, height, values).ok_or_else(|| bad("array shape mismatch"))?;
    let dem = Dem {
        elevation,
        transform: GeoTransform(transform),
        crs: Some(crs),
        nodata,
        pixel_is: PixelIs::Area,
        format: DemFormat::Memory,
        sample_type: "float32".into(),
        path: PathBuf::from(name.unwrap_or_else(|| "array".into())),
    };
    let terrain = py.detach(move || {
        Terrain::from_dem(&dem, &params, &mut NoProgress)
            .map_err(|e| format!("building the workspace: {}", chain(&e)))
    });
    terrain.map(Workspace::new).map_err(bad)
}

/// The embedded synthetic terrain of `thalweg demo` (no data needed).
#[pyfunction]
#[pyo3(signature = (width=256, height=256, cell_size=60.0, seed=7))]
fn synthetic_workspace(
    py: Python<'_>,
    width: usize,
    height: usize,
    cell_size: f64,
    seed: u64,
) -> PyResult<Workspace> {
    let params = SyntheticParams {
        width,
        height,
        cell_size_m: cell_size,
        seed,
        ..SyntheticParams::default()
    };
    let terrain = py.detach(move || synthetic::generate(&params).map_err(|e| chain(&e)));
    terrain.map(Workspace::new).map_err(bad)
}

/// A point `(lat, lon, alt)` from Python.
type LatLonAlt = (f64, f64, Option<f64>);

#[pymethods]
impl Workspace {
    /// Columns of the workspace grid.
    #[getter]
    fn width(&self) -> usize {
        self.inner.terrain.width()
    }
    /// Rows of the workspace grid.
    #[getter]
    fn height(&self) -> usize {
        self.inner.terrain.height()
    }
    /// Cell size in metres.
    #[getter]
    fn cell_size(&self) -> f64 {
        self.inner.terrain.cell_size()
    }
    /// The workspace's name (the source file's stem).
    #[getter]
    fn name(&self) -> String {
        self.inner.terrain.name.clone()
    }
    /// The workspace CRS as `EPSG:N` when known, else its PROJ string.
    #[getter]
    fn crs(&self) -> String {
        let c = self.inner.terrain.crs();
        match c.epsg() {
            Some(code) => format!("EPSG:{code}"),
            None => c.proj4().to_string(),
        }
    }
    /// GDAL-order geotransform of the workspace grid (outer corner of the NW cell).
    #[getter]
    fn transform(&self) -> [f64; 6] {
        self.inner.terrain.geotransform().0
    }
    /// Cells of the source that were nodata, filled, no-fly: a dict.
    fn nodata_report(&self) -> PyResult<String> {
        serde_json::to_string(&self.inner.terrain.nodata).map_err(bad)
    }
    /// Elevations (float32, row 0 north, NaN = no-fly) as raw bytes.
    fn elevation_bytes<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        let data = self.inner.terrain.elevation().data();
        let mut out = Vec::with_capacity(data.len() * 4);
        for v in data {
            out.extend_from_slice(&v.to_ne_bytes());
        }
        PyBytes::new(py, &out)
    }
    /// Workspace metres `(x, y)` of a lat/lon.
    fn from_latlon(&self, lat: f64, lon: f64) -> PyResult<(f64, f64)> {
        latlon_to_ws(&self.inner.terrain, lat, lon, "point")
    }
    /// Lat/lon of workspace metres `(x, y)`.
    fn to_latlon(&self, x: f64, y: f64) -> PyResult<(f64, f64)> {
        self.inner
            .terrain
            .to_latlon(x, y)
            .map_err(|e| bad(e.to_string()))
    }
    /// Terrain elevation at a lat/lon (None over no-fly cells or off the map).
    fn elevation_at(&self, lat: f64, lon: f64) -> PyResult<Option<f64>> {
        let (x, y) = latlon_to_ws(&self.inner.terrain, lat, lon, "point")?;
        Ok(self.inner.terrain.elevation_at(x, y))
    }

    /// The start and goal `thalweg demo` picks on this workspace (two far-apart valley points),
    /// as `((lat, lon), (lat, lon))`; `None` when the default valley map is empty.
    fn demo_pair(&self, py: Python<'_>) -> PyResult<Option<((f64, f64), (f64, f64))>> {
        let map = py.detach(|| self.valley_map("{}"))?;
        let Some((a, b)) = thalweg::experiment::demo::pick_start_goal(&self.inner.terrain, &map)
        else {
            return Ok(None);
        };
        let t = &self.inner.terrain;
        let a = t.to_latlon(a.0, a.1).map_err(|e| bad(e.to_string()))?;
        let b = t.to_latlon(b.0, b.1).map_err(|e| bad(e.to_string()))?;
        Ok(Some((a, b)))
    }

    /// Detects valleys; returns `(method, count, mask_bytes (u8), distance_bytes (f32))`.
    fn valleys<'py>(
        &self,
        py: Python<'py>,
        params_json: &str,
    ) -> PyResult<(String, usize, Bound<'py, PyBytes>, Bound<'py, PyBytes>)> {
        let map = py.detach(|| self.valley_map(params_json))?;
        let mask: Vec<u8> = map.mask().data().iter().map(|&b| b as u8).collect();
        let mut dist = Vec::with_capacity(map.distance_grid().len() * 4);
        for v in map.distance_grid().data() {
            dist.extend_from_slice(&v.to_ne_bytes());
        }
        Ok((
            map.method.clone(),
            map.len(),
            PyBytes::new(py, &mask),
            PyBytes::new(py, &dist),
        ))
    }

    /// Plans one route (GIL released). See `thalweg.Workspace.plan` for the arguments.
    #[pyo3(signature = (start, goal, via=Vec::new(), aircraft_json=None, planner="hybrid-astar".to_string(), objective="default".to_string(), planner_params_json=None, epsilon=None, valleys_json="{}".to_string(), max_expansions=None, max_time=None, seed=0, start_heading=None, goal_heading=None, no_fly_json=None, threats_json=None, w_exposure=thalweg::visibility::exposure::DEFAULT_W_EXPOSURE, avoid_detection=false))]
    #[allow(clippy::too_many_arguments)]
    fn plan(
        &self,
        py: Python<'_>,
        start: LatLonAlt,
        goal: LatLonAlt,
        via: Vec<LatLonAlt>,
        aircraft_json: Option<String>,
        planner: String,
        objective: String,
        planner_params_json: Option<String>,
        epsilon: Option<f64>,
        valleys_json: String,
        max_expansions: Option<usize>,
        max_time: Option<f64>,
        seed: u64,
        start_heading: Option<f64>,
        goal_heading: Option<f64>,
        no_fly_json: Option<String>,
        threats_json: Option<String>,
        w_exposure: f64,
        avoid_detection: bool,
    ) -> PyResult<NativeRoute> {
        let t0 = Instant::now();
        if via.len() > thalweg::mission::legs::MAX_VIA {
            return Err(bad(format!(
                "{} via-points (at most {})",
                via.len(),
                thalweg::mission::legs::MAX_VIA
            )));
        }
        let aircraft = match &aircraft_json {
            Some(j) => {
                let a: Aircraft = overlay(&Aircraft::default(), j, "aircraft", None)?;
                a.validate().map_err(|e| bad(e.to_string()))?;
                a
            }
            None => Aircraft::default(),
        };
        let objective = match objective.as_str() {
            "default" => ObjectiveKind::Default,
            "paper" => ObjectiveKind::Paper,
            other => {
                return Err(bad(format!(
                    "objective '{other}': expected 'default' or 'paper'"
                )));
            }
        };
        let mut table = match &planner_params_json {
            Some(j) => json_to_toml_table(j)?,
            None => toml::Table::new(),
        };
        if let Some(eps) = epsilon {
            if planner != "hybrid-astar" {
                return Err(bad("epsilon applies to the hybrid-astar planner only"));
            }
            table.insert("epsilon".into(), toml::Value::Float(eps));
        }
        for (h, what) in [
            (start_heading, "start_heading"),
            (goal_heading, "goal_heading"),
        ] {
            if h.is_some_and(|h| !h.is_finite()) {
                return Err(bad(format!("{what} must be a finite number of degrees")));
            }
        }
        let budget = Budget {
            max_expansions: max_expansions.unwrap_or(Budget::default().max_expansions),
            max_time_s: max_time.unwrap_or(Budget::default().max_time_s),
        };
        if !(budget.max_time_s.is_finite() && budget.max_time_s > 0.0) {
            return Err(bad(format!(
                "max_time must be a positive number of seconds, got {}",
                budget.max_time_s
            )));
        }
        let mut terrain = &self.inner.terrain;
        let restricted;
        if let Some(j) = &no_fly_json {
            use thalweg::mission::airspace::{Zones, parse_geojson};
            let zones = parse_geojson(j, "no_fly").map_err(|e| bad(e.to_string()))?;
            let zones = Zones::project(terrain, &zones).map_err(|e| bad(e.to_string()))?;
            let mut named = vec![(start, "start".to_string())];
            named.extend(
                via.iter()
                    .enumerate()
                    .map(|(i, v)| (*v, format!("via[{i}]"))),
            );
            named.push((goal, "goal".to_string()));
            for (p, what) in &named {
                let (x, y) = latlon_to_ws(terrain, p.0, p.1, what)?;
                if let Some(z) = zones.containing(x, y) {
                    return Err(bad(format!(
                        "{what} ({}, {}) lies inside the no-fly zone '{}'",
                        p.0, p.1, z.name
                    )));
                }
            }
            let mut t = terrain.clone();
            t.set_airspace(zones);
            restricted = t;
            terrain = &restricted;
        }
        let terrain = terrain;
        // Threats: placed on the workspace here (bad input is a ValueError before any work);
        // their masking fields are computed with the GIL released, below.
        let threats = match &threats_json {
            Some(j) => thalweg::visibility::Threat::from_geojson(j, 0)
                .map_err(|e| bad(format!("threats: {e}")))?,
            None => Vec::new(),
        };
        if threats.len() > MAX_THREATS {
            return Err(bad(format!(
                "{} threats (at most {MAX_THREATS})",
                threats.len()
            )));
        }
        let sites = threats
            .iter()
            .map(|t| t.site(terrain))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| bad(format!("threats: {e}")))?;
        if avoid_detection && sites.is_empty() {
            return Err(bad("avoid_detection needs threats"));
        }
        if !(w_exposure.is_finite() && w_exposure >= 0.0) {
            return Err(bad(format!(
                "w_exposure must be a finite number >= 0, got {w_exposure}"
            )));
        }
        let (x0, y0) = latlon_to_ws(terrain, start.0, start.1, "start")?;
        let (x1, y1) = latlon_to_ws(terrain, goal.0, goal.1, "goal")?;
        let mut via_ws = Vec::with_capacity(via.len());
        for (i, v) in via.iter().enumerate() {
            let (x, y) = latlon_to_ws(terrain, v.0, v.1, &format!("via[{i}]"))?;
            via_ws.push(Endpoint {
                x,
                y,
                z: v.2,
                heading: None,
            });
        }
        let outcome = py.detach(|| -> PyResult<Result<NativeRoute, (bool, String)>> {
            let planner =
                registry::by_name(&planner, Some(&table)).map_err(|e| bad(e.to_string()))?;
            let valleys = self.valley_map(&valleys_json)?;
            let masking = if sites.is_empty() {
                None
            } else {
                Some(
                    thalweg::visibility::Masking::compute(
                        terrain,
                        &sites,
                        &thalweg::visibility::SweepParams::default(),
                        &mut NoProgress,
                    )
                    .map_err(|e| bad(format!("threats: {e}")))?,
                )
            };
            let mut problem = Problem::new(terrain, &valleys, (x0, y0), (x1, y1));
            problem.exposure = masking.as_ref().map(|m| thalweg::visibility::ExposureTerm {
                masking: m,
                w_exposure,
                avoid: avoid_detection,
            });
            problem.aircraft = aircraft;
            problem.start = Endpoint {
                x: x0,
                y: y0,
                z: start.2,
                // True bearings to the workspace's grid bearings.
                heading: start_heading.map(|h| {
                    terrain
                        .true_to_grid_bearing(x0, y0, h.to_radians())
                        .unwrap_or(h.to_radians())
                }),
            };
            problem.goal = Endpoint {
                x: x1,
                y: y1,
                z: goal.2,
                heading: goal_heading.map(|h| {
                    terrain
                        .true_to_grid_bearing(x1, y1, h.to_radians())
                        .unwrap_or(h.to_radians())
                }),
            };
            problem.objective = objective;
            problem.budget = budget;
            problem.seed = seed;
            let planned = match thalweg::mission::legs::plan_through(
                planner.as_ref(),
                &problem,
                &via_ws,
                &mut NoProgress,
            ) {
                Ok(m) => m,
                Err(e) if e.legs == 1 => return Ok(Err((e.is_outcome(), e.error.to_string()))),
                Err(e) => return Ok(Err((e.is_outcome(), e.to_string()))),
            };
            let route = planned.route;
            // The pipeline of `thalweg plan` after the search: the verdict, the legs' metrics,
            // the mission reduction (the waypoints of the exports), the times.
            let delivery = thalweg::mission::deliver::deliver(
                &route,
                &planned.legs,
                terrain,
                &valleys,
                &aircraft,
                &Default::default(),
                &thalweg::mission::deliver::DeliverParams::for_aircraft(&aircraft),
                &mut NoProgress,
            )
            .map_err(|e| bad(format!("converting the route: {e}")))?;
            let mut geo = delivery.geo;
            let m = geo.metrics;
            if let Some(mk) = &masking {
                geo.exposure = Some(thalweg::visibility::exposure::evaluate(
                    &route,
                    mk,
                    aircraft.airspeed_mps,
                ));
                geo.seen_by = thalweg::visibility::exposure::seen_by_per_sample(&route, mk);
            }
            Ok(Ok(NativeRoute {
                route,
                geo,
                metrics: m,
                call_time_s: 0.0,
            }))
        })?;
        match outcome {
            Ok(mut r) => {
                r.call_time_s = t0.elapsed().as_secs_f64();
                Ok(r)
            }
            Err((true, msg)) => Err(NoRoute::new_err(msg)),
            Err((false, msg)) => Err(bad(msg)),
        }
    }
}

/// Most threats in one plan call (each is one masking sweep over the workspace).
const MAX_THREATS: usize = 64;

/// Lat/lon → workspace metres, with messages in the user's terms (and a hint when swapped).
fn latlon_to_ws(terrain: &Terrain, lat: f64, lon: f64, what: &str) -> PyResult<(f64, f64)> {
    if !lat.is_finite() || !lon.is_finite() {
        return Err(bad(format!(
            "{what} ({lat}, {lon}): coordinates must be finite"
        )));
    }
    if !(-90.0..=90.0).contains(&lat) || !(-180.0..=180.0).contains(&lon) {
        return Err(bad(format!(
            "{what} ({lat}, {lon}): latitude must be within ±90 and longitude within ±180"
        )));
    }
    let (x, y) = terrain
        .from_latlon(lat, lon)
        .map_err(|e| bad(format!("{what} ({lat}, {lon}): {e}")))?;
    if !terrain.contains(x, y) {
        let swapped = (-90.0..=90.0).contains(&lon)
            && terrain
                .from_latlon(lon, lat)
                .is_ok_and(|(sx, sy)| terrain.contains(sx, sy));
        return Err(bad(format!(
            "{what} ({lat}, {lon}) is off the map of workspace {}{}",
            terrain.name,
            if swapped {
                "; latitude and longitude look swapped (points are (lat, lon))"
            } else {
                ""
            }
        )));
    }
    Ok((x, y))
}

fn json_to_toml_table(j: &str) -> PyResult<toml::Table> {
    let v: Value = serde_json::from_str(j).map_err(|e| bad(format!("planner parameters: {e}")))?;
    fn conv(v: &Value) -> Result<toml::Value, String> {
        Ok(match v {
            Value::Bool(b) => toml::Value::Boolean(*b),
            Value::Number(n) => match n.as_i64() {
                Some(i) => toml::Value::Integer(i),
                None => toml::Value::Float(n.as_f64().ok_or("number out of range")?),
            },
            Value::String(s) => toml::Value::String(s.clone()),
            Value::Array(a) => toml::Value::Array(a.iter().map(conv).collect::<Result<_, _>>()?),
            Value::Object(o) => {
                let mut t = toml::Table::new();
                for (k, v) in o {
                    t.insert(k.clone(), conv(v)?);
                }
                toml::Value::Table(t)
            }
            Value::Null => return Err("null is not a parameter value".into()),
        })
    }
    match conv(&v).map_err(|e| bad(format!("planner parameters: {e}")))? {
        toml::Value::Table(t) => Ok(t),
        _ => Err(bad("planner parameters: expected a mapping")),
    }
}

/// A planned route with its metrics and geographic samples.
#[pyclass(frozen, module = "thalweg._thalweg")]
struct NativeRoute {
    route: Route,
    geo: GeoRoute,
    metrics: Metrics,
    call_time_s: f64,
}

#[pymethods]
impl NativeRoute {
    /// The planner's name.
    #[getter]
    fn planner(&self) -> String {
        self.route.planner.clone()
    }
    /// The independent checker's verdict.
    #[getter]
    fn flyable(&self) -> bool {
        self.metrics.flyability.flyable
    }
    /// Wall time of the whole native call (s), for measuring the Python overhead.
    #[getter]
    fn call_time_s(&self) -> f64 {
        self.call_time_s
    }
    /// Metrics and search statistics as JSON.
    fn metrics_json(&self) -> PyResult<String> {
        let mut metrics = serde_json::to_value(self.metrics).map_err(bad)?;
        if let (Some(m), Some(e)) = (metrics.as_object_mut(), &self.geo.exposure) {
            m.insert("exposure".into(), serde_json::to_value(e).map_err(bad)?);
        }
        let v = serde_json::json!({
            "metrics": metrics,
            "stats": self.route.stats,
        });
        serde_json::to_string(&v).map_err(bad)
    }
    /// Dense samples as `(name, float64 bytes)` columns.
    fn columns<'py>(&self, py: Python<'py>) -> Vec<(&'static str, Bound<'py, PyBytes>)> {
        let col = |f: &dyn Fn(usize) -> f64| -> Vec<u8> {
            let mut out = Vec::with_capacity(self.geo.samples.len() * 8);
            for i in 0..self.geo.samples.len() {
                out.extend_from_slice(&f(i).to_ne_bytes());
            }
            out
        };
        let g = &self.geo.samples;
        let r = &self.route.samples;
        let cols: Vec<(&'static str, Vec<u8>)> = vec![
            ("s_m", col(&|i| g[i].s_m)),
            ("lat", col(&|i| g[i].lat_deg)),
            ("lon", col(&|i| g[i].lon_deg)),
            ("alt_msl_m", col(&|i| g[i].alt_msl_m)),
            ("terrain_m", col(&|i| g[i].terrain_m)),
            ("agl_m", col(&|i| g[i].agl_m)),
            ("heading_deg", col(&|i| g[i].heading_deg)),
            ("pitch_deg", col(&|i| g[i].pitch_deg)),
            ("valley_distance_m", col(&|i| g[i].valley_distance_m)),
            ("x_m", col(&|i| r.get(i).map_or(f64::NAN, |p| p.x))),
            ("y_m", col(&|i| r.get(i).map_or(f64::NAN, |p| p.y))),
            (
                "seen_by",
                col(&|i| self.geo.seen_by.get(i).map_or(0.0, |&n| n as f64)),
            ),
        ];
        cols.into_iter()
            .map(|(n, b)| (n, PyBytes::new(py, &b)))
            .collect()
    }
    /// Mission waypoints `(lat, lon, alt_msl_m)`.
    fn waypoints(&self) -> Vec<(f64, f64, f64)> {
        self.geo
            .waypoints
            .iter()
            .map(|w| (w.lat_deg, w.lon_deg, w.alt_msl_m))
            .collect()
    }
    /// The route in the format of a file extension (`geojson`, `kml`, `gpx`, `csv`, `plan`).
    fn export(&self, py: Python<'_>, extension: &str) -> PyResult<String> {
        let ext = extension.trim_start_matches('.');
        let format = Format::from_path(std::path::Path::new(&format!("route.{ext}")))
            .map_err(|e| bad(e.to_string()))?;
        py.detach(|| {
            let mut buf = Vec::new();
            export::write_route_to(&mut buf, format, &self.geo).map_err(|e| bad(chain(&e)))?;
            String::from_utf8(buf).map_err(bad)
        })
    }
    /// Writes the route to `path` (format from the extension, written atomically).
    fn write(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        py.detach(|| {
            export::write_route(&path, &self.geo)
                .map(|_| ())
                .map_err(|e| bad(chain(&e)))
        })
    }
}

/// The extensions `NativeRoute.export` and `write` accept.
#[pyfunction]
fn route_formats() -> Vec<&'static str> {
    vec!["geojson", "kml", "gpx", "csv", "plan"]
}

/// The native module.
#[pymodule]
fn _thalweg(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("NoRoute", m.py().get_type::<NoRoute>())?;
    m.add_class::<Workspace>()?;
    m.add_class::<NativeRoute>()?;
    m.add_function(wrap_pyfunction!(open_workspace, m)?)?;
    m.add_function(wrap_pyfunction!(workspace_from_array, m)?)?;
    m.add_function(wrap_pyfunction!(synthetic_workspace, m)?)?;
    m.add_function(wrap_pyfunction!(route_formats, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
