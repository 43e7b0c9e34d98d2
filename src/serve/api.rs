//! The JSON API: plan, route outputs (exports, profile), terrain profile, valleys, status.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use axum::Json;
use axum::extract::rejection::JsonRejection;
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use serde_json::{Value, json};

use super::AppState;
use super::workspace::{LatLonBox, Workspace};
use crate::export::waypoints::AltitudeFrame;
use crate::export::{self, Format, GeoRoute};
use crate::mission::deliver::{self, Actions, DeliverParams};
use crate::mission::file::{Stop, StopRole, check_stop};
use crate::mission::legs::MultiLeg;
use crate::plan::{Aircraft, Budget, Endpoint, ObjectiveKind, PlanError, Problem, registry};
use crate::progress::Progress;
use crate::terrain::{Crop, Terrain};
use crate::visibility::exposure::DEFAULT_W_EXPOSURE;
use crate::visibility::{ExposureTerm, Masking, Threat};

/// An error answer: status, a machine-readable kind and the message shown to the user.
#[derive(Debug)]
pub(crate) struct ApiError {
    pub(crate) status: StatusCode,
    kind: &'static str,
    message: String,
    retry_after_s: Option<u64>,
}

impl ApiError {
    pub(crate) fn bad_request(message: impl Into<String>) -> Self {
        Self {
            status: StatusCode::BAD_REQUEST,
            kind: "bad_request",
            message: message.into(),
            retry_after_s: None,
        }
    }
    pub(crate) fn not_found(message: impl Into<String>) -> Self {
        Self {
            status: StatusCode::NOT_FOUND,
            kind: "not_found",
            message: message.into(),
            retry_after_s: None,
        }
    }
    fn no_route(message: impl Into<String>) -> Self {
        Self {
            status: StatusCode::UNPROCESSABLE_ENTITY,
            kind: "no_route",
            message: message.into(),
            retry_after_s: None,
        }
    }
    pub(crate) fn busy(message: String, retry_after_s: u64) -> Self {
        Self {
            status: StatusCode::SERVICE_UNAVAILABLE,
            kind: "busy",
            message,
            retry_after_s: Some(retry_after_s),
        }
    }
    pub(crate) fn rate_limited(message: String, retry_after_s: u64) -> Self {
        Self {
            status: StatusCode::TOO_MANY_REQUESTS,
            kind: "rate_limited",
            message,
            retry_after_s: Some(retry_after_s),
        }
    }
    /// A 422: the route has no autopilot mission (its waypoints could not be reduced with the
    /// fly-by guarantee).
    fn no_mission(message: impl Into<String>) -> Self {
        Self {
            status: StatusCode::UNPROCESSABLE_ENTITY,
            kind: "no_mission",
            message: message.into(),
            retry_after_s: None,
        }
    }
    /// A 500 with `message`: the server's fault, never the request's.
    pub(crate) fn internal(message: impl Into<String>) -> Self {
        Self {
            status: StatusCode::INTERNAL_SERVER_ERROR,
            kind: "internal",
            message: message.into(),
            retry_after_s: None,
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let body = json!({
            "error": self.message,
            "kind": self.kind,
            "status": self.status.as_u16(),
        });
        let mut r = (self.status, Json(body)).into_response();
        if let Some(s) = self.retry_after_s {
            r.headers_mut()
                .insert(header::RETRY_AFTER, HeaderValue::from(s));
        }
        r
    }
}

/// A JSON body rejected by axum (malformed, wrong types, too large, wrong content type).
fn json_rejection(e: JsonRejection) -> ApiError {
    let status = e.status();
    let mut err = ApiError::bad_request(format!("invalid request body: {}", e.body_text()));
    match status {
        StatusCode::PAYLOAD_TOO_LARGE => {
            err.status = status;
            err.kind = "too_large";
        }
        StatusCode::UNSUPPORTED_MEDIA_TYPE => {
            err.status = status;
            err.kind = "unsupported_media_type";
        }
        _ => {}
    }
    err
}

/// Request counters for `/api/status`.
#[derive(Debug, Default)]
pub(crate) struct Counters {
    plans_ok: AtomicU64,
    plans_no_route: AtomicU64,
    plans_bad: AtomicU64,
}

/// A route kept for export and profile requests.
pub(crate) struct StoredRoute {
    geo: GeoRoute,
    safety_margin_m: f64,
    /// Why the route has no reduced mission (its autopilot exports are then refused).
    mission_error: Option<String>,
}

/// The last id handed out and the kept routes, oldest first.
type RouteList = (u64, VecDeque<(u64, Arc<StoredRoute>)>);

/// The last planned routes, by id (oldest dropped first).
pub(crate) struct RouteStore {
    inner: Mutex<RouteList>,
    capacity: usize,
}

impl RouteStore {
    pub(crate) fn new(capacity: usize) -> Self {
        Self {
            inner: Mutex::new((0, VecDeque::new())),
            capacity: capacity.max(1),
        }
    }
    fn insert(&self, r: StoredRoute) -> u64 {
        let mut g = self.inner.lock().unwrap_or_else(|p| p.into_inner());
        g.0 += 1;
        let id = g.0;
        g.1.push_back((id, Arc::new(r)));
        while g.1.len() > self.capacity {
            g.1.pop_front();
        }
        id
    }
    fn get(&self, id: u64) -> Option<Arc<StoredRoute>> {
        let g = self.inner.lock().unwrap_or_else(|p| p.into_inner());
        g.1.iter().find(|(i, _)| *i == id).map(|(_, r)| r.clone())
    }
}

// ---------------------------------------------------------------------------------------------
// Request parsing

/// `[lat, lon]` or `[lat, lon, alt_msl_m]`.
fn point(v: &[f64], what: &str) -> Result<(f64, f64, Option<f64>), ApiError> {
    if !(2..=3).contains(&v.len()) {
        return Err(ApiError::bad_request(format!(
            "{what} must be [lat, lon] or [lat, lon, alt], got {} numbers",
            v.len()
        )));
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(ApiError::bad_request(format!(
            "{what}: coordinates must be finite"
        )));
    }
    let (lat, lon) = (v[0], v[1]);
    if !(-90.0..=90.0).contains(&lat) || !(-180.0..=180.0).contains(&lon) {
        return Err(ApiError::bad_request(format!(
            "{what}: latitude {lat} / longitude {lon} out of range"
        )));
    }
    Ok((lat, lon, v.get(2).copied()))
}

/// Objective names, as on the command line.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "snake_case")]
enum ObjectiveArg {
    Default,
    Paper,
}

/// Search limits a request may tighten (never loosen past the server's).
#[derive(Debug, Clone, Copy, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct Constraints {
    max_expansions: Option<u64>,
    max_time_s: Option<f64>,
}

/// The body of `POST /api/plan`. Optional fields default as in `thalweg plan`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct PlanRequest {
    /// `[lat, lon]`, `[lat, lon, alt]` or a [`Stop`] object (`lat`, `lon`, optional `alt_m`,
    /// `heading_deg`, `airspeed_mps`), as a mission file's start.
    start: Value,
    /// As `start`; a `Stop` object may give `hold_s` and `hold_radius_m` (a hold at the goal).
    goal: Value,
    #[serde(default)]
    start_heading_deg: Option<f64>,
    #[serde(default)]
    goal_heading_deg: Option<f64>,
    /// Intermediate points, flown in order: `[lat, lon]`, `[lat, lon, alt]` or [`Stop`]
    /// objects (a mission file's waypoints: heading, the airspeed of the next leg, a hold).
    #[serde(default)]
    via: Vec<Value>,
    /// No-fly polygons: rings of `[lat, lon]` (closed or not).
    #[serde(default)]
    no_fly: Vec<Vec<Vec<f64>>>,
    #[serde(default)]
    aircraft: Option<Aircraft>,
    #[serde(default)]
    planner: Option<String>,
    #[serde(default)]
    planner_params: Option<serde_json::Map<String, Value>>,
    #[serde(default)]
    epsilon: Option<f64>,
    /// Hybrid A* planning quality, as `thalweg plan --quality`: `fast` (the first inflated
    /// route, no improvement: for live previews while a point is dragged), `balanced` (the
    /// default) or `best`.
    #[serde(default)]
    quality: Option<String>,
    #[serde(default)]
    objective: Option<ObjectiveArg>,
    #[serde(default)]
    constraints: Constraints,
    #[serde(default)]
    seed: Option<u64>,
    /// Threats (radars, observers): an array of [`ThreatSpec`] objects, or a GeoJSON
    /// FeatureCollection of Points as `thalweg plan --threats FILE.geojson` reads.
    #[serde(default)]
    threats: Option<Value>,
    /// Objective cost per metre flown while seen, per unit of threat weight (`--w-exposure`).
    #[serde(default)]
    w_exposure: Option<f64>,
    /// Never be seen by a threat (`--avoid-detection`).
    #[serde(default)]
    avoid_detection: Option<bool>,
    /// The mission's waypoint tolerance (m), as `--waypoint-tolerance`.
    #[serde(default)]
    waypoint_tolerance_m: Option<f64>,
    /// The most mission waypoints, as `--max-waypoints`.
    #[serde(default)]
    max_waypoints: Option<usize>,
    /// Extra height (m) the mission may fly above the profile, as `--waypoint-climb-allowance`.
    #[serde(default)]
    waypoint_climb_allowance_m: Option<f64>,
    /// Altitude frame of the autopilot missions: `amsl` (default) or `terrain`, as
    /// `--mission-altitude`.
    #[serde(default)]
    mission_altitude: Option<String>,
    /// Departure time (ISO-8601 UTC), as `--departure`.
    #[serde(default)]
    departure: Option<String>,
    /// Reduce the waypoints to a mission (default `true`); `false` for live previews, whose
    /// autopilot exports are then refused.
    #[serde(default)]
    reduce_waypoints: Option<bool>,
}

/// One threat of a plan request: the fields of `--threat LAT,LON[,HEIGHT_AGL_M[,RANGE_KM]]`
/// and of the `--threats` GeoJSON properties.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct ThreatSpec {
    /// `[lat, lon]`.
    position: Vec<f64>,
    #[serde(default)]
    height_agl_m: Option<f64>,
    #[serde(default)]
    range_km: Option<f64>,
    #[serde(default)]
    name: Option<String>,
    #[serde(default)]
    weight: Option<f64>,
}

/// Most vertices over all no-fly polygons of one request.
const MAX_NO_FLY_VERTICES: usize = 10_000;

/// Longest threat name (characters).
const MAX_THREAT_NAME: usize = 100;

/// The threats of a request, checked as the CLI checks `--threat` and `--threats`: at most
/// `max` of them, each named `T1`, `T2`, … unless it has a name.
fn threats_of(v: Option<Value>, max: usize) -> Result<Vec<Threat>, ApiError> {
    let bad = |m: String| ApiError::bad_request(m);
    let out = match v {
        None | Some(Value::Null) => Vec::new(),
        Some(Value::Array(items)) => {
            if items.len() > max {
                return Err(bad(format!(
                    "too many threats: {} (limit {max})",
                    items.len()
                )));
            }
            let mut out = Vec::with_capacity(items.len());
            for (i, item) in items.into_iter().enumerate() {
                let spec: ThreatSpec =
                    serde_json::from_value(item).map_err(|e| bad(format!("threats[{i}]: {e}")))?;
                if spec.position.len() != 2 {
                    return Err(bad(format!(
                        "threats[{i}].position must be [lat, lon], got {} numbers",
                        spec.position.len()
                    )));
                }
                let name = spec.name.unwrap_or_else(|| format!("T{}", i + 1));
                let mut t = Threat::new(name, spec.position[0], spec.position[1]);
                if let Some(h) = spec.height_agl_m {
                    t.height_agl_m = h;
                }
                if let Some(r) = spec.range_km {
                    t.range_m = r * 1000.0;
                }
                if let Some(w) = spec.weight {
                    t.weight = w;
                }
                t.validate()
                    .map_err(|e| bad(format!("threats[{i}]: {e}")))?;
                out.push(t);
            }
            out
        }
        Some(doc @ Value::Object(_)) => {
            let n = doc["features"].as_array().map_or(1, Vec::len);
            if n > max {
                return Err(bad(format!("too many threats: {n} (limit {max})")));
            }
            Threat::from_geojson(&doc.to_string(), 0).map_err(|e| bad(format!("threats: {e}")))?
        }
        Some(_) => {
            return Err(bad(
                "threats must be an array of {\"position\": [lat, lon], \"height_agl_m\", \"range_km\", \"name\", \"weight\"} objects or a GeoJSON FeatureCollection of Points".into(),
            ));
        }
    };
    if let Some((i, t)) = out
        .iter()
        .enumerate()
        .find(|(_, t)| t.name.chars().count() > MAX_THREAT_NAME)
    {
        return Err(bad(format!(
            "threats[{i}]: the name has {} characters (limit {MAX_THREAT_NAME})",
            t.name.chars().count()
        )));
    }
    Ok(out)
}

/// One point of a request: `[lat, lon]`, `[lat, lon, alt]` or a [`Stop`] object, checked
/// (coordinates in range, the stop's fields by the mission-file rules of its `role`).
fn stop_of(v: &Value, what: &str, role: StopRole) -> Result<Stop, ApiError> {
    let stop = match v {
        Value::Array(items) => {
            let mut nums = Vec::with_capacity(items.len());
            for x in items {
                nums.push(x.as_f64().ok_or_else(|| {
                    ApiError::bad_request(format!("{what}: coordinates must be numbers"))
                })?);
            }
            let (lat, lon, alt_m) = point(&nums, what)?;
            Stop {
                lat,
                lon,
                alt_m,
                heading_deg: None,
                airspeed_mps: None,
                hold_s: None,
                hold_radius_m: None,
            }
        }
        Value::Object(_) => {
            let s: Stop = serde_json::from_value(v.clone())
                .map_err(|e| ApiError::bad_request(format!("{what}: {e}")))?;
            let mut nums = vec![s.lat, s.lon];
            nums.extend(s.alt_m);
            point(&nums, what)?;
            s
        }
        _ => {
            return Err(ApiError::bad_request(format!(
                "{what} must be [lat, lon], [lat, lon, alt] or an object {{\"lat\", \"lon\", \"alt_m\", \"heading_deg\", \"airspeed_mps\", \"hold_s\", \"hold_radius_m\"}}"
            )));
        }
    };
    check_stop(&stop, role, what).map_err(|e| ApiError::bad_request(e.to_string()))?;
    Ok(stop)
}

/// A checked plan request.
struct PlanJob {
    /// Start, via-points, goal: `(lat, lon, alt)`.
    points: Vec<(f64, f64, Option<f64>)>,
    /// True headings (degrees) at the points, `None` = free.
    headings: Vec<Option<f64>>,
    /// Per-leg airspeeds and holds.
    actions: Actions,
    /// How the route becomes a mission.
    deliver: DeliverParams,
    no_fly: Vec<Vec<(f64, f64)>>,
    aircraft: Aircraft,
    planner: String,
    table: toml::Table,
    objective: ObjectiveKind,
    budget: Budget,
    seed: u64,
    threats: Vec<Threat>,
    w_exposure: f64,
    avoid_detection: bool,
}

fn check(req: PlanRequest, limits: &super::Limits) -> Result<PlanJob, ApiError> {
    let mut stops = vec![stop_of(&req.start, "start", StopRole::Start)?];
    let threats = threats_of(req.threats, limits.max_threats)?;
    let avoid_detection = req.avoid_detection.unwrap_or(false);
    if avoid_detection && threats.is_empty() {
        return Err(ApiError::bad_request(
            "avoid_detection needs threats: give threats [{\"position\": [lat, lon]}, ...]",
        ));
    }
    let w_exposure = req.w_exposure.unwrap_or(DEFAULT_W_EXPOSURE);
    if !(w_exposure.is_finite() && w_exposure >= 0.0) {
        return Err(ApiError::bad_request(format!(
            "w_exposure must be a finite number >= 0, got {w_exposure}"
        )));
    }
    if req.via.len() > limits.max_via {
        return Err(ApiError::bad_request(format!(
            "too many via-points: {} (limit {})",
            req.via.len(),
            limits.max_via
        )));
    }
    for (i, v) in req.via.iter().enumerate() {
        stops.push(stop_of(v, &format!("via[{i}]"), StopRole::Waypoint)?);
    }
    stops.push(stop_of(&req.goal, "goal", StopRole::Goal)?);
    for h in [req.start_heading_deg, req.goal_heading_deg]
        .into_iter()
        .flatten()
    {
        if !h.is_finite() {
            return Err(ApiError::bad_request(
                "headings must be finite numbers of degrees",
            ));
        }
    }
    let n = stops.len();
    for (k, h, what) in [
        (0, req.start_heading_deg, "start"),
        (n - 1, req.goal_heading_deg, "goal"),
    ] {
        if let Some(h) = h {
            if stops[k].heading_deg.is_some_and(|g| g != h) {
                return Err(ApiError::bad_request(format!(
                    "{what}_heading_deg and {what}.heading_deg differ: give one of them"
                )));
            }
            stops[k].heading_deg = Some(h);
        }
    }
    let points: Vec<(f64, f64, Option<f64>)> =
        stops.iter().map(|s| (s.lat, s.lon, s.alt_m)).collect();
    let headings: Vec<Option<f64>> = stops.iter().map(|s| s.heading_deg).collect();
    let vertices: usize = req.no_fly.iter().map(Vec::len).sum();
    if vertices > MAX_NO_FLY_VERTICES {
        return Err(ApiError::bad_request(format!(
            "no-fly polygons have {vertices} vertices in all (limit {MAX_NO_FLY_VERTICES})"
        )));
    }
    let mut no_fly = Vec::with_capacity(req.no_fly.len());
    for (i, ring) in req.no_fly.iter().enumerate() {
        if ring.len() < 3 {
            return Err(ApiError::bad_request(format!(
                "no_fly[{i}] needs at least 3 vertices, got {}",
                ring.len()
            )));
        }
        let mut r = Vec::with_capacity(ring.len());
        for (j, v) in ring.iter().enumerate() {
            let (lat, lon, _) = point(v, &format!("no_fly[{i}][{j}]"))?;
            r.push((lat, lon));
        }
        no_fly.push(r);
    }
    let aircraft = req.aircraft.unwrap_or_default();
    aircraft
        .validate()
        .map_err(|e| ApiError::bad_request(format!("aircraft: {e}")))?;
    let actions =
        deliver::actions(&stops, &aircraft).map_err(|e| ApiError::bad_request(e.to_string()))?;
    let mut deliver = DeliverParams::for_aircraft(&aircraft);
    if let Some(t) = req.waypoint_tolerance_m {
        deliver.reduce.tolerance_m = t;
    }
    if let Some(n) = req.max_waypoints {
        deliver.reduce.max_waypoints = n;
    }
    if let Some(c) = req.waypoint_climb_allowance_m {
        deliver.reduce.climb_allowance_m = c;
    }
    deliver
        .reduce
        .validate(&aircraft)
        .map_err(|e| ApiError::bad_request(e.to_string()))?;
    deliver.altitude_frame = match req.mission_altitude.as_deref() {
        None | Some("amsl") => AltitudeFrame::Amsl,
        Some("terrain") => AltitudeFrame::Terrain,
        Some(o) => {
            return Err(ApiError::bad_request(format!(
                "mission_altitude must be \"amsl\" or \"terrain\", got \"{o}\""
            )));
        }
    };
    deliver.reduce_waypoints = req.reduce_waypoints.unwrap_or(true);
    if let Some(d) = &req.departure {
        deliver.departure_unix_s = Some(
            crate::mission::timing::parse_iso8601(d)
                .map_err(|e| ApiError::bad_request(format!("departure: {e}")))?,
        );
    }
    let planner = req.planner.unwrap_or_else(|| "hybrid-astar".into());
    let mut table = match req.planner_params {
        None => toml::Table::new(),
        Some(m) => match toml::Value::try_from(Value::Object(m)) {
            Ok(toml::Value::Table(t)) => t,
            Ok(_) | Err(_) => {
                return Err(ApiError::bad_request(
                    "planner_params must be an object of numbers, booleans and strings (no nulls)",
                ));
            }
        },
    };
    if let Some(eps) = req.epsilon {
        if planner != "hybrid-astar" {
            return Err(ApiError::bad_request(
                "epsilon applies to hybrid-astar only",
            ));
        }
        table.insert("epsilon".into(), toml::Value::Float(eps));
    }
    if let Some(q) = &req.quality {
        if planner != "hybrid-astar" {
            return Err(ApiError::bad_request(
                "quality applies to hybrid-astar only",
            ));
        }
        crate::plan::registry::set_quality(&mut table, q)
            .map_err(|e| ApiError::bad_request(format!("quality {e}")))?;
    }
    let max_exp = limits.max_expansions as u64;
    let max_expansions = match req.constraints.max_expansions {
        None => max_exp,
        Some(n) if (1..=max_exp).contains(&n) => n,
        Some(n) => {
            return Err(ApiError::bad_request(format!(
                "constraints.max_expansions must be in 1..={max_exp}, got {n}"
            )));
        }
    };
    let max_time_s = match req.constraints.max_time_s {
        None => limits.max_plan_time_s,
        Some(t) if t.is_finite() && t > 0.0 && t <= limits.max_plan_time_s => t,
        Some(t) => {
            return Err(ApiError::bad_request(format!(
                "constraints.max_time_s must be in (0, {}] seconds, got {t}",
                limits.max_plan_time_s
            )));
        }
    };
    Ok(PlanJob {
        points,
        headings,
        actions,
        deliver,
        no_fly,
        aircraft,
        planner,
        table,
        objective: match req.objective.unwrap_or(ObjectiveArg::Default) {
            ObjectiveArg::Default => ObjectiveKind::Default,
            ObjectiveArg::Paper => ObjectiveKind::Paper,
        },
        budget: Budget {
            max_expansions: max_expansions as usize,
            max_time_s,
        },
        seed: req.seed.unwrap_or(0),
        threats,
        w_exposure,
        avoid_detection,
    })
}

// ---------------------------------------------------------------------------------------------
// Planning

/// Cancels library work when the request is dropped or its deadline passes.
struct Cancel {
    flag: Arc<AtomicBool>,
    deadline: Instant,
}

impl Progress for Cancel {
    fn is_cancelled(&self) -> bool {
        self.flag.load(Ordering::Relaxed) || Instant::now() > self.deadline
    }
}

/// Sets the flag when dropped while armed (the client went away before the plan finished).
struct CancelOnDrop(Option<Arc<AtomicBool>>);

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        if let Some(f) = self.0.take() {
            f.store(true, Ordering::Relaxed);
        }
    }
}

fn plan_error(e: PlanError, budget: &Budget) -> ApiError {
    match e {
        PlanError::Cancelled => ApiError::no_route(format!(
            "no route: the plan was stopped at its time budget of {} s",
            budget.max_time_s
        )),
        e if e.is_outcome() => {
            let m = e.to_string();
            ApiError::no_route(if m.starts_with("no route") {
                m
            } else {
                format!("no route: {m}")
            })
        }
        e => ApiError::bad_request(e.to_string()),
    }
}

/// Where each point lies, or which one is outside every source.
fn locate_all(state: &AppState, points: &[(f64, f64, Option<f64>)]) -> Result<usize, ApiError> {
    let pts: Vec<(f64, f64)> = points.iter().map(|p| (p.0, p.1)).collect();
    if let Some(s) = state.sources.find(&pts) {
        return Ok(s);
    }
    let n = points.len();
    let name = |i: usize| {
        if i == 0 {
            "start".to_string()
        } else if i + 1 == n {
            "goal".to_string()
        } else {
            format!("via[{}]", i - 1)
        }
    };
    let cover: Vec<String> = state
        .sources
        .list
        .iter()
        .map(|s| {
            format!(
                "{}: lat {:.4}..{:.4}, lon {:.4}..{:.4}",
                s.name, s.bounds.south, s.bounds.north, s.bounds.west, s.bounds.east
            )
        })
        .collect();
    for (i, &(lat, lon)) in pts.iter().enumerate() {
        if !state
            .sources
            .list
            .iter()
            .any(|s| s.locate(lat, lon).is_some())
        {
            return Err(ApiError::bad_request(format!(
                "{} ({lat}, {lon}) is off the map (served terrain: {})",
                name(i),
                cover.join("; ")
            )));
        }
    }
    Err(ApiError::bad_request(format!(
        "the points are not all on one source (served terrain: {})",
        cover.join("; ")
    )))
}

/// A copy of `terrain` with the no-fly polygons as airspace ([`crate::mission::airspace`]):
/// every cell a polygon touches is closed and the checker tests the route against the polygons
/// exactly. A start, via-point or goal inside a polygon is bad input naming both.
fn with_no_fly(
    terrain: &Terrain,
    polys: &[Vec<(f64, f64)>],
    points: &[(f64, f64, Option<f64>)],
) -> Result<Terrain, ApiError> {
    use crate::mission::airspace::{Zone, Zones};
    let zones: Vec<Zone> = polys
        .iter()
        .enumerate()
        .map(|(i, ring)| Zone {
            name: format!("no_fly[{i}]"),
            polygons: vec![vec![ring.clone()]],
            floor: None,
            ceiling: None,
        })
        .collect();
    let zones = Zones::project(terrain, &zones)
        .map_err(|e| ApiError::bad_request(format!("no_fly: {e}")))?;
    let n = points.len();
    for (i, &(lat, lon, _)) in points.iter().enumerate() {
        let what = match i {
            0 => "start".to_string(),
            i if i + 1 == n => "goal".to_string(),
            i => format!("via[{}]", i - 1),
        };
        let (x, y) = terrain
            .from_latlon(lat, lon)
            .map_err(|e| ApiError::bad_request(format!("{what}: {e}")))?;
        if let Some(z) = zones.containing(x, y) {
            return Err(ApiError::bad_request(format!(
                "{what} ({lat}, {lon}) lies inside the no-fly zone {}",
                z.name
            )));
        }
    }
    let mut t = terrain.clone();
    t.set_airspace(zones);
    Ok(t)
}

/// Plans leg by leg through the via-points (each leg at its own airspeed) and joins the legs
/// into one route ([`crate::mission::legs::plan_through_with`]).
fn plan_legs(
    job: &PlanJob,
    terrain: &Terrain,
    ws: &Workspace,
    masking: Option<&Masking>,
    progress: &mut Cancel,
) -> Result<MultiLeg, ApiError> {
    let planner = registry::by_name(&job.planner, Some(&job.table))
        .map_err(|e| ApiError::bad_request(e.to_string()))?;
    let mut xy = Vec::with_capacity(job.points.len());
    for (i, &(lat, lon, alt)) in job.points.iter().enumerate() {
        let (x, y) = terrain
            .from_latlon(lat, lon)
            .map_err(|e| ApiError::bad_request(format!("point {i}: {e}")))?;
        // True bearings (the request's) to the workspace's grid bearings.
        let heading = job.headings[i].map(|h| {
            terrain
                .true_to_grid_bearing(x, y, h.to_radians())
                .unwrap_or(h.to_radians())
        });
        xy.push(Endpoint {
            x,
            y,
            z: alt,
            heading,
        });
    }
    let (Some(&first), Some(&last)) = (xy.first(), xy.last()) else {
        return Err(ApiError::internal("no legs planned"));
    };
    let mut problem = Problem::new(terrain, &ws.valleys, (first.x, first.y), (last.x, last.y));
    problem.aircraft = job.aircraft;
    problem.objective = job.objective;
    problem.seed = job.seed;
    problem.budget = job.budget;
    problem.exposure = masking.map(|m| ExposureTerm {
        masking: m,
        w_exposure: job.w_exposure,
        avoid: job.avoid_detection,
    });
    problem.start = first;
    problem.goal = last;
    let via = &xy[1..xy.len() - 1];
    // Hybrid A* on the workspace's own terrain reuses the per-goal preprocessing of earlier
    // plans (same routes; `crate::plan::hybrid_astar::prepared`). Not with no-fly polygons:
    // their terrain is a modified copy.
    let cached;
    let planner: &dyn crate::plan::Planner =
        match (job.planner.as_str(), std::ptr::eq(terrain, &ws.terrain)) {
            ("hybrid-astar", true) => {
                match toml::Value::Table(job.table.clone()).try_into::<crate::plan::HybridAStar>() {
                    Ok(p) => {
                        cached = crate::plan::hybrid_astar::Cached {
                            planner: p,
                            cache: &ws.heuristics,
                        };
                        &cached
                    }
                    Err(_) => planner.as_ref(),
                }
            }
            _ => planner.as_ref(),
        };
    crate::mission::legs::plan_through_with(
        planner,
        &problem,
        via,
        &job.actions.leg_aircraft,
        progress,
    )
    .map_err(|e| {
        let api = plan_error(e.error, &job.budget);
        if e.legs > 1 {
            ApiError {
                message: format!("leg {} of {}: {}", e.leg, e.legs, api.message),
                ..api
            }
        } else {
            api
        }
    })
}

struct Planned {
    id: u64,
    body: Value,
    cached: bool,
    total_ms: f64,
    /// Threats given and masking fields computed for this plan (the rest were kept).
    masking: Option<(usize, usize)>,
}

/// Checks that every threat lies on source `src` (the route's), naming the first that does not.
fn locate_threats(state: &AppState, src: usize, threats: &[Threat]) -> Result<(), ApiError> {
    let s = &state.sources.list[src];
    for (i, t) in threats.iter().enumerate() {
        if s.locate(t.lat, t.lon).is_none() {
            return Err(ApiError::bad_request(format!(
                "threats[{i}] '{}' ({}, {}) is off the map of the route's source ({}: lat {:.4}..{:.4}, lon {:.4}..{:.4})",
                t.name,
                t.lat,
                t.lon,
                s.name,
                s.bounds.south,
                s.bounds.north,
                s.bounds.west,
                s.bounds.east
            )));
        }
    }
    Ok(())
}

fn run_plan(state: &AppState, job: PlanJob, cancel: Arc<AtomicBool>) -> Result<Planned, ApiError> {
    let t0 = Instant::now();
    let mut progress = Cancel {
        flag: cancel,
        deadline: t0 + std::time::Duration::from_secs_f64(job.budget.max_time_s + 1.0),
    };
    let src = locate_all(state, &job.points)?;
    locate_threats(state, src, &job.threats)?;
    // A cropped workspace holds the threats too: a masking field needs the terrain between a
    // threat and the route (a box holds every sight line between two points inside it).
    let pts: Vec<(f64, f64)> = job
        .points
        .iter()
        .map(|p| (p.0, p.1))
        .chain(job.threats.iter().map(|t| (t.lat, t.lon)))
        .collect();
    let (ws, cached) = state
        .sources
        .workspace_for(src, &pts, &mut progress)
        .map_err(|m| {
            if progress.is_cancelled() {
                ApiError::no_route(format!(
                    "no route: the plan was stopped at its time budget of {} s",
                    job.budget.max_time_s
                ))
            } else {
                ApiError::bad_request(m)
            }
        })?;
    let masked;
    let terrain = if job.no_fly.is_empty() {
        &ws.terrain
    } else {
        masked = with_no_fly(&ws.terrain, &job.no_fly, &job.points)?;
        &masked
    };
    let masking = if job.threats.is_empty() {
        None
    } else {
        let m = ws.masking(&job.threats, &mut progress).map_err(|e| {
            if progress.is_cancelled() {
                ApiError::no_route(format!(
                    "no route: the plan was stopped at its time budget of {} s",
                    job.budget.max_time_s
                ))
            } else {
                ApiError::bad_request(format!("threats: {e}"))
            }
        })?;
        Some(m)
    };
    let planned = plan_legs(
        &job,
        terrain,
        &ws,
        masking.as_ref().map(|m| &m.0),
        &mut progress,
    )?;
    let route = planned.route;
    // The verdict per leg, the legs' metrics, the mission reduction, holds and times: the
    // pipeline of `thalweg plan`.
    let delivery = deliver::deliver(
        &route,
        &planned.legs,
        terrain,
        &ws.valleys,
        &job.aircraft,
        &job.actions,
        &job.deliver,
        &mut progress,
    )
    .map_err(|e| ApiError::internal(e.to_string()))?;
    let mut geo = delivery.geo;
    if let Some((mk, _)) = &masking {
        geo.exposure = Some(crate::visibility::exposure::evaluate(
            &route,
            mk,
            job.aircraft.airspeed_mps,
        ));
        geo.seen_by = crate::visibility::exposure::seen_by_per_sample(&route, mk);
    }
    let body = export::geojson::to_value(&geo);
    // Without a reduced mission (no fly-by guarantee) the autopilot exports are refused.
    let mission_error = geo.mission_error.clone();
    let id = state.routes.insert(StoredRoute {
        geo,
        safety_margin_m: job.aircraft.safety_margin_m,
        mission_error,
    });
    Ok(Planned {
        id,
        body,
        cached,
        total_ms: t0.elapsed().as_secs_f64() * 1e3,
        masking: masking.map(|(mk, computed)| (mk.len(), computed)),
    })
}

/// `POST /api/plan`.
pub(crate) async fn plan(
    State(state): State<Arc<AppState>>,
    body: Result<Json<serde_json::Map<String, Value>>, JsonRejection>,
) -> Result<Response, ApiError> {
    let counted = |r: Result<Response, ApiError>| {
        let c = &state.counters;
        match &r {
            Ok(_) => c.plans_ok.fetch_add(1, Ordering::Relaxed),
            Err(e) if e.kind == "no_route" => c.plans_no_route.fetch_add(1, Ordering::Relaxed),
            Err(_) => c.plans_bad.fetch_add(1, Ordering::Relaxed),
        };
        r
    };
    // An object first (a struct would also take a JSON array, field by field), then the fields.
    let req: PlanRequest = match body.map_err(json_rejection).and_then(|Json(m)| {
        serde_path_to_error::deserialize(Value::Object(m))
            .map_err(|e| ApiError::bad_request(format!("invalid request body: {e}")))
    }) {
        Ok(r) => r,
        Err(e) => return counted(Err(e)),
    };
    let job = match check(req, &state.limits) {
        Ok(j) => j,
        Err(e) => return counted(Err(e)),
    };
    let ticket = state.gate.enter().await?;
    let cancel = Arc::new(AtomicBool::new(false));
    let mut guard = CancelOnDrop(Some(cancel.clone()));
    let st = state.clone();
    let joined = tokio::task::spawn_blocking(move || {
        let _ticket = ticket;
        run_plan(&st, job, cancel)
    })
    .await;
    guard.0 = None;
    let planned = match joined {
        Ok(r) => r,
        Err(e) => Err(ApiError::internal(format!("the planner failed: {e}"))),
    };
    counted(planned.map(|p| {
        let mut h = HeaderMap::new();
        h.insert("x-route-id", HeaderValue::from(p.id));
        h.insert(
            header::LOCATION,
            HeaderValue::from_str(&format!("/api/routes/{}/geojson", p.id))
                .unwrap_or(HeaderValue::from_static("/")),
        );
        h.insert(
            "x-workspace",
            HeaderValue::from_static(if p.cached { "cached" } else { "built" }),
        );
        if let Ok(v) = HeaderValue::from_str(&format!("{:.3}", p.total_ms)) {
            h.insert("x-plan-ms", v);
        }
        if let Some((n, computed)) = p.masking
            && let Ok(v) = HeaderValue::from_str(&format!("{n} threats, {computed} computed"))
        {
            h.insert("x-masking", v);
        }
        h.insert(
            header::CONTENT_TYPE,
            HeaderValue::from_static("application/geo+json"),
        );
        (h, serde_json::to_vec(&p.body).unwrap_or_default()).into_response()
    }))
}

// ---------------------------------------------------------------------------------------------
// Route outputs

/// `GET /api/routes/{id}/{what}`: an export (`geojson`, `json`, `kml`, `gpx`, `csv`, `plan`)
/// or `profile`.
pub(crate) async fn route_output(
    State(state): State<Arc<AppState>>,
    Path((id, what)): Path<(String, String)>,
) -> Result<Response, ApiError> {
    let id: u64 = id
        .parse()
        .map_err(|_| ApiError::bad_request(format!("route id '{id}' is not a number")))?;
    let r = state.routes.get(id).ok_or_else(|| {
        ApiError::not_found(format!(
            "route {id} is not kept (the server keeps the last {}); plan it again",
            state.limits.route_store
        ))
    })?;
    if what == "profile" {
        return Ok(Json(route_profile(id, &r, state.limits.max_profile_samples)).into_response());
    }
    let format = Format::from_path(std::path::Path::new(&format!("route.{what}"))).map_err(|_| {
        ApiError::bad_request(format!(
            "unknown route format '{what}'; supported: geojson, json, kml, gpx, csv, plan, profile"
        ))
    })?;
    if let (Some(e), Format::QgcPlan | Format::MavWaypoints) = (&r.mission_error, format) {
        // As `thalweg plan -o mission.plan`: no autopilot mission without the fly-by guarantee.
        return Err(ApiError::no_mission(format!(
            "no mission for this route: {e}"
        )));
    }
    let mut buf = Vec::new();
    export::write_route_to(&mut buf, format, &r.geo)
        .map_err(|e| ApiError::internal(e.to_string()))?;
    let ctype = match format {
        Format::GeoJson => "application/geo+json",
        Format::Kml => "application/vnd.google-earth.kml+xml",
        Format::Gpx => "application/gpx+xml",
        Format::Csv => "text/csv; charset=utf-8",
        Format::QgcPlan => "application/json",
        Format::MavWaypoints => "text/plain; charset=utf-8",
    };
    let disp = format!(
        "attachment; filename=\"thalweg-route-{id}.{}\"",
        format.extension()
    );
    let mut h = HeaderMap::new();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static(ctype));
    if let Ok(v) = HeaderValue::from_str(&disp) {
        h.insert(header::CONTENT_DISPOSITION, v);
    }
    Ok((h, buf).into_response())
}

fn r1(v: f64) -> Value {
    if v.is_finite() {
        json!((v * 10.0).round() / 10.0)
    } else {
        Value::Null
    }
}

fn r7(v: f64) -> Value {
    json!((v * 1e7).round() / 1e7)
}

fn route_profile(id: u64, r: &StoredRoute, max: usize) -> Value {
    let n = r.geo.samples.len();
    let step = n.div_ceil(max.max(2)).max(1);
    let seen = (r.geo.exposure.is_some() && r.geo.seen_by.len() == n).then_some(&r.geo.seen_by);
    let samples: Vec<Value> = r
        .geo
        .samples
        .iter()
        .enumerate()
        .filter(|(i, _)| i % step == 0 || *i + 1 == n)
        .map(|(i, s)| {
            let mut v = json!({
                "s_m": r1(s.s_m), "lat": r7(s.lat_deg), "lon": r7(s.lon_deg),
                "alt_msl_m": r1(s.alt_msl_m), "terrain_m": r1(s.terrain_m), "agl_m": r1(s.agl_m),
            });
            if let Some(seen) = seen {
                v["seen_by"] = json!(seen[i]);
            }
            v
        })
        .collect();
    json!({
        "route_id": id,
        "planner": r.geo.planner,
        "safety_margin_m": r.safety_margin_m,
        "length_m": r1(r.geo.samples.last().map(|s| s.s_m).unwrap_or(0.0)),
        "min_clearance_m": r1(r.geo.metrics.flyability.min_clearance_m),
        "samples": samples,
    })
}

// ---------------------------------------------------------------------------------------------
// Terrain profile of a polyline

/// The body of `POST /api/profile`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct ProfileRequest {
    line: Vec<Vec<f64>>,
    #[serde(default)]
    step_m: Option<f64>,
}

/// `POST /api/profile`: terrain (and altitude, when every vertex has one) along a polyline.
pub(crate) async fn profile(
    State(state): State<Arc<AppState>>,
    body: Result<Json<ProfileRequest>, JsonRejection>,
) -> Result<Json<Value>, ApiError> {
    let Json(req) = body.map_err(json_rejection)?;
    let lim = &state.limits;
    if req.line.len() < 2 || req.line.len() > lim.max_profile_vertices {
        return Err(ApiError::bad_request(format!(
            "line needs 2..={} vertices, got {}",
            lim.max_profile_vertices,
            req.line.len()
        )));
    }
    let mut pts = Vec::with_capacity(req.line.len());
    for (i, v) in req.line.iter().enumerate() {
        pts.push(point(v, &format!("line[{i}]"))?);
    }
    if let Some(s) = req.step_m
        && !(s.is_finite() && s > 0.0)
    {
        return Err(ApiError::bad_request(format!(
            "step_m must be a positive number of metres, got {s}"
        )));
    }
    let src = state
        .sources
        .list
        .iter()
        .find(|s| s.locate(pts[0].0, pts[0].1).is_some())
        .ok_or_else(|| {
            ApiError::bad_request(format!(
                "line[0] ({}, {}) is off the map",
                pts[0].0, pts[0].1
            ))
        })?;
    let t = &src.base.terrain;
    let with_alt = pts.iter().all(|p| p.2.is_some());
    let mut xy = Vec::with_capacity(pts.len());
    for (i, p) in pts.iter().enumerate() {
        let (x, y) = t
            .from_latlon(p.0, p.1)
            .map_err(|e| ApiError::bad_request(format!("line[{i}]: {e}")))?;
        xy.push((x, y, p.2.unwrap_or(f64::NAN)));
    }
    let total: f64 = xy
        .windows(2)
        .map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1))
        .sum();
    let step = req
        .step_m
        .unwrap_or(t.cell_size())
        .max(total / lim.max_profile_samples.max(2) as f64)
        .max(1e-3);
    let mut samples = Vec::new();
    let mut s_acc = 0.0;
    let push = |x: f64, y: f64, z: f64, s: f64, samples: &mut Vec<Value>| {
        let ground = t.elevation_at(x, y);
        let (lat, lon) = t.to_latlon(x, y).unwrap_or((f64::NAN, f64::NAN));
        let mut o = json!({
            "s_m": r1(s), "lat": r7(lat), "lon": r7(lon),
            "terrain_m": ground.map(r1).unwrap_or(Value::Null),
        });
        if with_alt {
            o["alt_msl_m"] = r1(z);
            o["agl_m"] = ground.map(|g| r1(z - g)).unwrap_or(Value::Null);
        }
        samples.push(o);
    };
    for w in xy.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len = (b.0 - a.0).hypot(b.1 - a.1);
        let n = ((len / step).ceil() as usize).max(1);
        for k in 0..n {
            let f = k as f64 / n as f64;
            push(
                a.0 + f * (b.0 - a.0),
                a.1 + f * (b.1 - a.1),
                a.2 + f * (b.2 - a.2),
                s_acc + f * len,
                &mut samples,
            );
        }
        s_acc += len;
    }
    let last = xy[xy.len() - 1];
    push(last.0, last.1, last.2, s_acc, &mut samples);
    Ok(Json(json!({
        "source": src.name,
        "length_m": r1(total),
        "step_m": step,
        "samples": samples,
    })))
}

// ---------------------------------------------------------------------------------------------
// Valleys

/// Query of `GET /api/valleys`.
#[derive(Debug, Deserialize)]
pub(crate) struct ValleysQuery {
    bbox: Option<String>,
}

/// `GET /api/valleys?bbox=S,W,N,E`: the valley points of every source in the box, as GeoJSON
/// (one `MultiPoint` feature per source).
pub(crate) async fn valleys(
    State(state): State<Arc<AppState>>,
    q: Result<Query<ValleysQuery>, axum::extract::rejection::QueryRejection>,
) -> Result<Json<Value>, ApiError> {
    let Query(q) = q.map_err(|e| ApiError::bad_request(e.body_text()))?;
    let b = parse_bbox(&q.bbox)?;
    let mut features = Vec::new();
    let mut count = 0usize;
    for s in &state.sources.list {
        if let Some(b) = &b
            && !s.bounds.intersects(b)
        {
            continue;
        }
        let t = &s.base.terrain;
        let mut coords = Vec::new();
        for p in s.base.valleys.points() {
            let Ok((lat, lon)) = t.to_latlon(p[0], p[1]) else {
                continue;
            };
            if let Some(b) = &b
                && !b.contains(lat, lon)
            {
                continue;
            }
            count += 1;
            if count > state.limits.max_valley_points {
                return Err(ApiError::bad_request(format!(
                    "the box holds more than {} valley points; ask for a smaller bbox",
                    state.limits.max_valley_points
                )));
            }
            coords.push(json!([r7(lon), r7(lat)]));
        }
        features.push(json!({
            "type": "Feature",
            "geometry": { "type": "MultiPoint", "coordinates": coords },
            "properties": {
                "kind": "valleys",
                "source": s.name,
                "method": s.base.valleys.method,
                "cell_size_m": t.cell_size(),
                "points": coords.len(),
            }
        }));
    }
    Ok(Json(
        json!({ "type": "FeatureCollection", "features": features }),
    ))
}

/// `GET /api/thalwegs?bbox=S,W,N,E`: the vectorised thalwegs of every source in the box
/// ([`crate::valley::polyline`]: the valley mask thinned and traced into polylines), as GeoJSON
/// (one `MultiLineString` feature per source). A line leaving the box is cut into its runs
/// inside it (runs of one vertex are dropped).
pub(crate) async fn thalwegs(
    State(state): State<Arc<AppState>>,
    q: Result<Query<ValleysQuery>, axum::extract::rejection::QueryRejection>,
) -> Result<Json<Value>, ApiError> {
    let Query(q) = q.map_err(|e| ApiError::bad_request(e.body_text()))?;
    let b = parse_bbox(&q.bbox)?;
    let mut features = Vec::new();
    let mut count = 0usize;
    for s in &state.sources.list {
        if let Some(b) = &b
            && !s.bounds.intersects(b)
        {
            continue;
        }
        let t = &s.base.terrain;
        let w = t.width();
        let mut lines = Vec::new();
        for line in crate::valley::polyline::thalweg_lines(s.base.valleys.mask()) {
            let mut run: Vec<Value> = Vec::new();
            for i in line {
                let (x, y) = t.cell_center(i % w, i / w);
                let inside = t
                    .to_latlon(x, y)
                    .ok()
                    .filter(|&(lat, lon)| b.as_ref().is_none_or(|b| b.contains(lat, lon)));
                match inside {
                    Some((lat, lon)) => {
                        count += 1;
                        if count > state.limits.max_valley_points {
                            return Err(ApiError::bad_request(format!(
                                "the box holds more than {} thalweg vertices; ask for a smaller bbox",
                                state.limits.max_valley_points
                            )));
                        }
                        run.push(json!([r7(lon), r7(lat)]));
                    }
                    None => {
                        if run.len() >= 2 {
                            lines.push(Value::Array(std::mem::take(&mut run)));
                        }
                        run.clear();
                    }
                }
            }
            if run.len() >= 2 {
                lines.push(Value::Array(run));
            }
        }
        let vertices: usize = lines.iter().map(|l| l.as_array().map_or(0, Vec::len)).sum();
        features.push(json!({
            "type": "Feature",
            "geometry": { "type": "MultiLineString", "coordinates": lines },
            "properties": {
                "kind": "thalwegs",
                "source": s.name,
                "method": s.base.valleys.method,
                "cell_size_m": t.cell_size(),
                "lines": lines.len(),
                "vertices": vertices,
            }
        }));
    }
    Ok(Json(
        json!({ "type": "FeatureCollection", "features": features }),
    ))
}

/// Parses the `bbox=S,W,N,E` query of the valley endpoints.
fn parse_bbox(bbox: &Option<String>) -> Result<Option<LatLonBox>, ApiError> {
    Ok(match bbox {
        None => None,
        Some(s) => {
            let v: Vec<f64> = s
                .split(',')
                .map(|p| p.trim().parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|_| {
                    ApiError::bad_request(format!("bbox '{s}': expected 4 comma-separated numbers"))
                })?;
            if v.len() != 4 || v.iter().any(|x| !x.is_finite()) {
                return Err(ApiError::bad_request(format!(
                    "bbox '{s}': expected 4 comma-separated finite numbers"
                )));
            }
            let crop = Crop::BBox {
                south: v[0],
                west: v[1],
                north: v[2],
                east: v[3],
            };
            crop.validate()
                .map_err(|e| ApiError::bad_request(format!("bbox: {e}")))?;
            Some(LatLonBox {
                south: v[0],
                west: v[1],
                north: v[2],
                east: v[3],
            })
        }
    })
}

// ---------------------------------------------------------------------------------------------
// Status

/// `GET /api/status`.
pub(crate) async fn status(State(state): State<Arc<AppState>>) -> Json<Value> {
    let sources: Vec<Value> = state
        .sources
        .list
        .iter()
        .map(|s| {
            let t = &s.base.terrain;
            let (lo, hi) = t.elevation_range();
            json!({
                "name": s.name,
                "kind": s.kind,
                "bounds": [s.bounds.south, s.bounds.west, s.bounds.north, s.bounds.east],
                "size": [t.width(), t.height()],
                "cell_size_m": t.cell_size(),
                "native_cell_size_m": s.native_cell_m,
                "full_resolution": s.base_is_native,
                "elevation_m": [lo, hi],
                "valley_points": s.base.valleys.len(),
                "crs": t.crs().to_string(),
                "prepare_s": s.base.build_s,
                "suggested": s.suggested.map(|[a, b]| json!({"start": a, "goal": b})),
            })
        })
        .collect();
    let l = &state.limits;
    let (tiles, tile_bytes, hits, misses) = state.tiles.stats();
    let c = &state.counters;
    let masking = state.sources.masking_stats();
    Json(json!({
        "name": "thalweg",
        "version": env!("CARGO_PKG_VERSION"),
        "uptime_s": state.started.elapsed().as_secs_f64(),
        "sources": sources,
        "planners": registry::PLANNERS,
        "formats": ["geojson", "kml", "gpx", "csv", "plan"],
        "limits": {
            "plan_slots": l.plan_slots,
            "plan_queue": l.plan_queue,
            "max_plan_time_s": l.max_plan_time_s,
            "max_expansions": l.max_expansions,
            "max_body_bytes": l.max_body_bytes,
            "max_workspace_cells": l.max_workspace_cells,
            "max_via": l.max_via,
            "max_threats": l.max_threats,
            "rate_per_s": l.rate_per_s,
            "rate_burst": l.rate_burst,
        },
        "plans": {
            "in_flight": state.gate.in_flight(),
            "ok": c.plans_ok.load(Ordering::Relaxed),
            "no_route": c.plans_no_route.load(Ordering::Relaxed),
            "rejected": c.plans_bad.load(Ordering::Relaxed),
        },
        "workspaces": {
            "cached": state.sources.cached(),
            "built": state.sources.builds.load(Ordering::Relaxed),
        },
        "tiles": { "cached": tiles, "bytes": tile_bytes, "hits": hits, "misses": misses },
        "masking": { "fields": masking.0, "bytes": masking.1 },
    }))
}

/// Fallback: a JSON 404.
pub(crate) async fn not_found(uri: axum::http::Uri) -> ApiError {
    ApiError::not_found(format!("no such resource: {}", uri.path()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_are_checked() {
        assert!(point(&[1.0, 2.0], "start").is_ok());
        assert_eq!(point(&[1.0, 2.0, 300.0], "goal").unwrap().2, Some(300.0));
        let e = point(&[1.0], "start").unwrap_err();
        assert!(e.message.contains("[lat, lon]"), "{}", e.message);
        let e = point(&[91.0, 0.0], "goal").unwrap_err();
        assert!(e.message.contains("out of range"), "{}", e.message);
    }

    #[test]
    fn no_fly_polygons_close_the_terrain_and_endpoints_inside_are_named() {
        let t = Terrain::from_fn(40, 40, 30.0, "flat", |_, _| 100.0).unwrap();
        let ll = |x: f64, y: f64| t.to_latlon(x, y).unwrap();
        let sq = vec![
            ll(300.0, 300.0),
            ll(900.0, 300.0),
            ll(900.0, 900.0),
            ll(300.0, 900.0),
        ];
        let (a, b, c) = (ll(100.0, 100.0), ll(1100.0, 1100.0), ll(600.0, 600.0));
        let ends = [(a.0, a.1, None), (b.0, b.1, None)];
        let m = with_no_fly(&t, std::slice::from_ref(&sq), &ends).unwrap();
        assert!(m.elevation_at(600.0, 600.0).is_none());
        assert!(m.elevation_at(100.0, 100.0).is_some());
        assert!(m.airspace().is_some());
        let e = with_no_fly(&t, &[sq], &[ends[0], (c.0, c.1, None), ends[1]]).unwrap_err();
        assert!(
            e.message.contains("via[0]") && e.message.contains("no_fly[0]"),
            "{}",
            e.message
        );
    }
}
