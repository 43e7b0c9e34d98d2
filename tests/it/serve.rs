//! `thalweg serve`: HTTP tests of every endpoint against a server started in-process on an
//! ephemeral loopback port, with responses checked against the served OpenAPI document.
#![cfg(feature = "serve")]

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use serde_json::{Value, json};
use thalweg::progress::NoProgress;
use thalweg::serve::{Limits, ServeConfig, Server, SourceSpec};

// ------------------------------------------------------------------------------------------
// A minimal HTTP/1.1 client (one request per connection).

pub struct Resp {
    pub status: u16,
    pub headers: Vec<(String, String)>,
    pub body: Vec<u8>,
}

impl Resp {
    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(k, _)| k.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.as_str())
    }
    pub fn json(&self) -> Value {
        serde_json::from_slice(&self.body).unwrap_or_else(|e| {
            panic!(
                "status {}: body is not JSON ({e}): {}",
                self.status,
                String::from_utf8_lossy(&self.body)
            )
        })
    }
    pub fn text(&self) -> String {
        String::from_utf8_lossy(&self.body).into_owned()
    }
}

fn dechunk(mut b: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    while let Some(nl) = b.windows(2).position(|w| w == b"\r\n") {
        let size_line = std::str::from_utf8(&b[..nl]).unwrap_or("0");
        let size =
            usize::from_str_radix(size_line.split(';').next().unwrap().trim(), 16).unwrap_or(0);
        if size == 0 {
            break;
        }
        b = &b[nl + 2..];
        out.extend_from_slice(&b[..size.min(b.len())]);
        b = &b[(size + 2).min(b.len())..];
    }
    out
}

pub fn request(
    addr: SocketAddr,
    method: &str,
    path: &str,
    ctype: Option<&str>,
    body: &[u8],
) -> Resp {
    let mut s = TcpStream::connect(addr).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(120))).unwrap();
    let mut head = format!("{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n");
    if let Some(c) = ctype {
        head.push_str(&format!("Content-Type: {c}\r\n"));
    }
    if method == "POST" {
        head.push_str(&format!("Content-Length: {}\r\n", body.len()));
    }
    head.push_str("\r\n");
    s.write_all(head.as_bytes()).unwrap();
    // A server may answer (e.g. 413) and close before reading a large body: ignore write errors.
    let _ = s.write_all(body);
    let mut raw = Vec::new();
    let _ = s.read_to_end(&mut raw);
    let end = raw
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .unwrap_or_else(|| panic!("no HTTP head in {:?}", String::from_utf8_lossy(&raw)));
    let head = String::from_utf8_lossy(&raw[..end]).into_owned();
    let mut lines = head.split("\r\n");
    let status: u16 = lines
        .next()
        .unwrap()
        .split(' ')
        .nth(1)
        .unwrap()
        .parse()
        .unwrap();
    let headers: Vec<(String, String)> = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
        .collect();
    let mut body = raw[end + 4..].to_vec();
    if headers
        .iter()
        .any(|(k, v)| k.eq_ignore_ascii_case("transfer-encoding") && v.contains("chunked"))
    {
        body = dechunk(&body);
    }
    Resp {
        status,
        headers,
        body,
    }
}

pub fn get(addr: SocketAddr, path: &str) -> Resp {
    request(addr, "GET", path, None, b"")
}

pub fn post_json(addr: SocketAddr, path: &str, v: &Value) -> Resp {
    request(
        addr,
        "POST",
        path,
        Some("application/json"),
        v.to_string().as_bytes(),
    )
}

// ------------------------------------------------------------------------------------------
// A small OpenAPI 3 schema checker (the subset the spec uses).

fn resolve<'a>(spec: &'a Value, schema: &'a Value) -> &'a Value {
    match schema.get("$ref").and_then(Value::as_str) {
        Some(r) => {
            let ptr = r.trim_start_matches('#');
            resolve(
                spec,
                spec.pointer(ptr).unwrap_or_else(|| panic!("bad $ref {r}")),
            )
        }
        None => schema,
    }
}

pub fn check_schema(spec: &Value, schema: &Value, v: &Value, at: &str) -> Result<(), String> {
    let s = resolve(spec, schema);
    if v.is_null() {
        return if s.get("nullable") == Some(&Value::Bool(true)) || s.get("type").is_none() {
            Ok(())
        } else {
            Err(format!("{at}: null where {s} expected"))
        };
    }
    if let Some(t) = s.get("type").and_then(Value::as_str) {
        let ok = match t {
            "object" => v.is_object(),
            "array" => v.is_array(),
            "string" => v.is_string(),
            "number" => v.is_number(),
            "integer" => v.is_i64() || v.is_u64(),
            "boolean" => v.is_boolean(),
            _ => true,
        };
        if !ok {
            return Err(format!("{at}: expected {t}, got {v}"));
        }
    }
    if let Some(e) = s.get("enum").and_then(Value::as_array)
        && !e.contains(v)
    {
        return Err(format!("{at}: {v} not in {e:?}"));
    }
    if let Some(req) = s.get("required").and_then(Value::as_array) {
        for r in req {
            let k = r.as_str().unwrap();
            if v.get(k).is_none() {
                return Err(format!("{at}: missing required '{k}'"));
            }
        }
    }
    if let (Some(props), Some(obj)) = (
        s.get("properties").and_then(Value::as_object),
        v.as_object(),
    ) {
        for (k, sub) in props {
            if let Some(x) = obj.get(k) {
                check_schema(spec, sub, x, &format!("{at}.{k}"))?;
            }
        }
        if s.get("additionalProperties") == Some(&Value::Bool(false)) {
            for k in obj.keys() {
                if !props.contains_key(k) {
                    return Err(format!("{at}: unexpected property '{k}'"));
                }
            }
        }
    }
    if let Some(a) = v.as_array() {
        if let Some(n) = s.get("minItems").and_then(Value::as_u64)
            && (a.len() as u64) < n
        {
            return Err(format!("{at}: fewer than {n} items"));
        }
        if let Some(n) = s.get("maxItems").and_then(Value::as_u64)
            && (a.len() as u64) > n
        {
            return Err(format!("{at}: more than {n} items"));
        }
        if let Some(items) = s.get("items") {
            for (i, x) in a.iter().enumerate() {
                check_schema(spec, items, x, &format!("{at}[{i}]"))?;
            }
        }
    }
    Ok(())
}

fn spec() -> &'static Value {
    static SPEC: OnceLock<Value> = OnceLock::new();
    SPEC.get_or_init(|| serde_json::from_str(thalweg::serve::openapi::SPEC).expect("spec is JSON"))
}

/// Checks `v` against the response schema the spec gives for `path`, `method`, `status`.
pub fn conforms(path: &str, method: &str, status: u16, ctype: &str, v: &Value) {
    let s = spec();
    let op = &s["paths"][path][method];
    assert!(op.is_object(), "spec has no {method} {path}");
    let resp = resolve(s, &op["responses"][status.to_string()]);
    assert!(
        resp.is_object(),
        "spec has no {status} response for {method} {path}"
    );
    let schema = &resp["content"][ctype]["schema"];
    assert!(
        schema.is_object(),
        "spec has no {ctype} schema for {status} {method} {path}"
    );
    if let Err(e) = check_schema(s, schema, v, "$") {
        panic!("{method} {path} {status} does not match the spec: {e}");
    }
}

/// Checks an error answer: status, spec conformance, kind, and that the message says `needle`.
fn expect_error(r: &Resp, path: &str, method: &str, status: u16, kind: &str, needle: &str) {
    assert_eq!(r.status, status, "{}", r.text());
    let v = r.json();
    conforms(path, method, status, "application/json", &v);
    assert_eq!(v["kind"], kind, "{v}");
    let msg = v["error"].as_str().unwrap();
    assert!(msg.contains(needle), "'{msg}' should mention '{needle}'");
}

// ------------------------------------------------------------------------------------------
// Servers

fn start(sources: Vec<SourceSpec>, limits: Limits) -> Server {
    let config = ServeConfig {
        sources,
        bind: SocketAddr::from(([127, 0, 0, 1], 0)),
        limits,
        ..ServeConfig::default()
    };
    Server::start(config, &mut NoProgress).expect("server starts")
}

fn no_rate_limit() -> Limits {
    Limits {
        rate_per_s: 0.0,
        ..Limits::default()
    }
}

/// The shared demo-terrain server most tests use.
fn demo() -> SocketAddr {
    static S: OnceLock<Server> = OnceLock::new();
    S.get_or_init(|| start(Vec::new(), no_rate_limit())).addr()
}

/// The demo's suggested start and goal (`[lat, lon]` each).
fn suggested(addr: SocketAddr) -> (Value, Value) {
    let st = get(addr, "/api/status").json();
    let s = &st["sources"][0]["suggested"];
    (s["start"].clone(), s["goal"].clone())
}

fn route_props(fc: &Value) -> &Value {
    &fc["features"][0]["properties"]
}

// ------------------------------------------------------------------------------------------
// Tests

#[test]
fn page_assets_status_and_spec() {
    let a = demo();
    let r = get(a, "/");
    assert_eq!(r.status, 200);
    assert!(r.header("content-type").unwrap().starts_with("text/html"));
    let html = r.text();
    assert!(html.contains("/assets/maplibre-gl.js") && html.contains("/assets/app.js"));
    for (asset, ctype) in [
        ("app.js", "text/javascript"),
        ("app.css", "text/css"),
        ("maplibre-gl.js", "text/javascript"),
        ("maplibre-gl.css", "text/css"),
        ("maplibre-gl-LICENSE.txt", "text/plain"),
    ] {
        let r = get(a, &format!("/assets/{asset}"));
        assert_eq!(r.status, 200, "{asset}");
        assert!(
            r.header("content-type").unwrap().starts_with(ctype),
            "{asset}"
        );
        assert!(r.body.len() > 100, "{asset}");
    }
    // MapLibre is stored gzipped: sent as is to a client accepting gzip, inflated otherwise.
    let plain = get(a, "/assets/maplibre-gl.js");
    assert!(plain.body.len() > 1_000_000 && plain.body[..2] != [0x1f, 0x8b]);
    assert!(plain.header("content-encoding").is_none());
    let mut s = TcpStream::connect(a).unwrap();
    s.write_all(
        format!(
            "GET /assets/maplibre-gl.js HTTP/1.1\r\nHost: {a}\r\nAccept-Encoding: gzip, br\r\n\
             Connection: close\r\n\r\n"
        )
        .as_bytes(),
    )
    .unwrap();
    let mut raw = Vec::new();
    let _ = s.read_to_end(&mut raw);
    let end = raw.windows(4).position(|w| w == b"\r\n\r\n").unwrap();
    let head = String::from_utf8_lossy(&raw[..end]).to_ascii_lowercase();
    assert!(head.contains("content-encoding: gzip"), "{head}");
    let mut inflated = Vec::new();
    flate2::read::GzDecoder::new(&raw[end + 4..])
        .read_to_end(&mut inflated)
        .unwrap();
    assert_eq!(inflated, plain.body);
    assert!(raw.len() - end < 400_000);
    assert_eq!(get(a, "/assets/secret.txt").status, 404);
    assert_eq!(get(a, "/assets/..%2FCargo.toml").status, 404);
    let nf = get(a, "/nothing/here");
    assert_eq!(nf.status, 404);
    assert_eq!(nf.json()["kind"], "not_found");

    let st = get(a, "/api/status");
    assert_eq!(st.status, 200);
    let v = st.json();
    conforms("/api/status", "get", 200, "application/json", &v);
    assert_eq!(v["sources"][0]["kind"], "demo");
    assert!(v["sources"][0]["valley_points"].as_u64().unwrap() > 100);
    assert!(v["planners"].as_array().unwrap().len() >= 6);

    let sp = get(a, "/api/openapi.json");
    assert_eq!(sp.status, 200);
    let doc = sp.json();
    assert!(doc["openapi"].as_str().unwrap().starts_with("3."));
    for p in [
        "/api/plan",
        "/api/status",
        "/api/profile",
        "/api/valleys",
        "/api/thalwegs",
        "/api/routes/{id}/{format}",
    ] {
        assert!(doc["paths"][p].is_object(), "{p} documented");
    }
}

#[test]
fn plan_returns_the_cli_geojson_and_every_export() {
    use thalweg::export;
    use thalweg::plan::{Problem, registry};
    use thalweg::terrain::synthetic::{self, SyntheticParams};
    use thalweg::valley::{self, ValleyParams};

    let a = demo();
    let (start, goal) = suggested(a);
    let r = post_json(a, "/api/plan", &json!({ "start": start, "goal": goal }));
    assert_eq!(r.status, 200, "{}", r.text());
    assert_eq!(r.header("content-type"), Some("application/geo+json"));
    let fc = r.json();
    conforms("/api/plan", "post", 200, "application/geo+json", &fc);
    let p = route_props(&fc);
    assert_eq!(p["kind"], "route");
    assert_eq!(p["planner"], "hybrid-astar");
    assert_eq!(p["flyable"], true, "{p}");

    // The same route through the library's own export (what `plan -o r.geojson` writes).
    let terrain = synthetic::generate(&SyntheticParams::default()).unwrap();
    let valleys = valley::detect(&terrain, &ValleyParams::default(), &mut NoProgress).unwrap();
    let ll = |v: &Value| (v[0].as_f64().unwrap(), v[1].as_f64().unwrap());
    let (s, g) = (ll(&start), ll(&goal));
    let s = terrain.from_latlon(s.0, s.1).unwrap();
    let g = terrain.from_latlon(g.0, g.1).unwrap();
    let problem = Problem::new(&terrain, &valleys, s, g);
    let route = registry::by_name("hybrid-astar", None)
        .unwrap()
        .plan(&problem, &mut NoProgress)
        .unwrap();
    // The same pipeline after the search as `thalweg plan`: the verdict, the mission
    // reduction, the times (the server must not skip any of it).
    let geo = thalweg::mission::deliver::deliver(
        &route,
        &[],
        &terrain,
        &valleys,
        &problem.aircraft,
        &Default::default(),
        &thalweg::mission::deliver::DeliverParams::for_aircraft(&problem.aircraft),
        &mut NoProgress,
    )
    .unwrap()
    .geo;
    // Through the same JSON text round trip as the response (serde_json's float parsing).
    let mut want: Value =
        serde_json::from_str(&export::geojson::to_value(&geo).to_string()).unwrap();
    let mut got = fc.clone();
    for v in [&mut want, &mut got] {
        let props = v["features"][0]["properties"].as_object_mut().unwrap();
        props.remove("plan_time_s");
        props.remove("preprocess_time_s");
    }
    if got != want {
        let dir = std::env::temp_dir();
        std::fs::write(dir.join("serve-got.json"), got.to_string()).unwrap();
        std::fs::write(dir.join("serve-want.json"), want.to_string()).unwrap();
        panic!(
            "the server's GeoJSON differs from the library export of the same plan: got {} want {} (both in {})",
            got["features"][0]["properties"],
            want["features"][0]["properties"],
            dir.display()
        );
    }

    // Every export format of `plan -o`, and the profile.
    let id = r.header("x-route-id").unwrap().to_string();
    assert_eq!(
        r.header("location"),
        Some(format!("/api/routes/{id}/geojson").as_str())
    );
    let gj = get(a, &format!("/api/routes/{id}/geojson"));
    assert_eq!(gj.status, 200);
    assert!(
        gj.header("content-disposition")
            .unwrap()
            .contains(".geojson")
    );
    assert_eq!(gj.json()["features"], fc["features"]);
    for (fmt, ctype, marker) in [
        ("kml", "application/vnd.google-earth.kml+xml", "<kml"),
        ("gpx", "application/gpx+xml", "<gpx"),
        ("csv", "text/csv", "lat"),
        ("plan", "application/json", "\"fileType\""),
        ("json", "application/geo+json", "FeatureCollection"),
    ] {
        let e = get(a, &format!("/api/routes/{id}/{fmt}"));
        if fmt == "plan" && geo.mission_error.is_some() {
            // The suggested pair's route has no reduced mission (see
            // `plans_are_reduced_missions_with_legs_airspeeds_and_holds`): as `plan -o x.plan`,
            // no autopilot mission without the fly-by guarantee.
            expect_error(
                &e,
                "/api/routes/{id}/{format}",
                "get",
                422,
                "no_mission",
                "fly-by",
            );
            continue;
        }
        assert_eq!(e.status, 200, "{fmt}: {}", e.text());
        assert!(
            e.header("content-type").unwrap().starts_with(ctype),
            "{fmt}"
        );
        assert!(
            e.text().contains(marker),
            "{fmt}: {}",
            &e.text()[..200.min(e.body.len())]
        );
        let want = {
            let mut b = Vec::new();
            let f = export::Format::from_path(std::path::Path::new(&format!("x.{fmt}"))).unwrap();
            export::write_route_to(&mut b, f, &geo).unwrap();
            b
        };
        if matches!(fmt, "kml" | "gpx" | "plan") {
            // Same writer, same route: the same file (these formats carry no timings).
            assert_eq!(e.text(), String::from_utf8(want).unwrap(), "{fmt}");
        }
    }
    let pr = get(a, &format!("/api/routes/{id}/profile"));
    assert_eq!(pr.status, 200);
    let prof = pr.json();
    conforms(
        "/api/routes/{id}/{format}",
        "get",
        200,
        "application/json",
        &prof,
    );
    let samples = prof["samples"].as_array().unwrap();
    assert!(samples.len() > 10);
    for s in samples {
        let (alt, ter, agl) = (
            s["alt_msl_m"].as_f64().unwrap(),
            s["terrain_m"].as_f64().unwrap(),
            s["agl_m"].as_f64().unwrap(),
        );
        assert!((alt - ter - agl).abs() < 0.2, "{s}");
    }
    assert!(
        (prof["length_m"].as_f64().unwrap() - samples.last().unwrap()["s_m"].as_f64().unwrap())
            .abs()
            < 0.2
    );

    expect_error(
        &get(a, "/api/routes/999999/kml"),
        "/api/routes/{id}/{format}",
        "get",
        404,
        "not_found",
        "plan it again",
    );
    expect_error(
        &get(a, &format!("/api/routes/{id}/shp")),
        "/api/routes/{id}/{format}",
        "get",
        400,
        "bad_request",
        "unknown route format 'shp'",
    );
    expect_error(
        &get(a, "/api/routes/abc/kml"),
        "/api/routes/{id}/{format}",
        "get",
        400,
        "bad_request",
        "not a number",
    );
}

#[test]
fn quality_fast_gives_the_first_route_and_balanced_improves_on_it() {
    let a = demo();
    let (start, goal) = suggested(a);
    let plan = |q: &str| {
        let r = post_json(
            a,
            "/api/plan",
            &json!({ "start": start, "goal": goal, "quality": q }),
        );
        assert_eq!(r.status, 200, "{}", r.text());
        conforms("/api/plan", "post", 200, "application/geo+json", &r.json());
        r.json()
    };
    let fast = plan("fast");
    let balanced = plan("balanced");
    let (f, b) = (route_props(&fast), route_props(&balanced));
    assert_eq!(f["flyable"], true, "{f}");
    assert_eq!(b["flyable"], true, "{b}");
    // Fast stops after the first (inflated) iteration; balanced starts from the same one and
    // only keeps what is better, so its cost is never higher.
    assert_eq!(f["search_iterations"], 1, "{f}");
    let cost = |p: &Value| p["cost"].as_f64().expect("cost");
    assert!(
        cost(b) <= cost(f) + 1e-9,
        "balanced {} > fast {}",
        cost(b),
        cost(f)
    );
    // The same request without a quality is the balanced plan.
    let default = post_json(a, "/api/plan", &json!({ "start": start, "goal": goal }));
    assert_eq!(default.status, 200, "{}", default.text());
    assert_eq!(
        route_props(&default.json())["cost"],
        b["cost"],
        "the default quality is balanced"
    );
}

#[test]
fn bad_plan_requests_are_4xx_with_clear_messages() {
    let a = demo();
    let (start, goal) = suggested(a);
    let p = "/api/plan";
    let raw = |body: &str, ctype: Option<&str>| request(a, "POST", p, ctype, body.as_bytes());
    expect_error(
        &raw("{\"start\": [1, 2", Some("application/json")),
        p,
        "post",
        400,
        "bad_request",
        "invalid request body",
    );
    expect_error(
        &raw("{}", Some("text/plain")),
        p,
        "post",
        415,
        "unsupported_media_type",
        "Content-Type",
    );
    expect_error(
        &raw("{\"start\": [0, 0]}", Some("application/json")),
        p,
        "post",
        400,
        "bad_request",
        "goal",
    );
    expect_error(
        &raw("[1, 2, 3]", Some("application/json")),
        p,
        "post",
        400,
        "bad_request",
        "invalid request body",
    );
    let with = |extra: Value| {
        let mut b = json!({ "start": start, "goal": goal });
        for (k, v) in extra.as_object().unwrap() {
            b[k] = v.clone();
        }
        post_json(a, p, &b)
    };
    expect_error(
        &with(json!({"start": [95.0, 0.0]})),
        p,
        "post",
        400,
        "bad_request",
        "out of range",
    );
    expect_error(
        &with(json!({"start": [1.0]})),
        p,
        "post",
        400,
        "bad_request",
        "[lat, lon]",
    );
    expect_error(
        &with(json!({"goal": [45.0, 7.0]})),
        p,
        "post",
        400,
        "bad_request",
        "goal (45, 7) is off the map",
    );
    expect_error(
        &with(json!({"planner": "teleport"})),
        p,
        "post",
        400,
        "bad_request",
        "unknown planner 'teleport'",
    );
    expect_error(
        &with(json!({"planner": "dijkstra", "epsilon": 1.5})),
        p,
        "post",
        400,
        "bad_request",
        "epsilon applies to hybrid-astar only",
    );
    expect_error(
        &with(json!({"planner": "dijkstra", "quality": "fast"})),
        p,
        "post",
        400,
        "bad_request",
        "quality applies to hybrid-astar only",
    );
    expect_error(
        &with(json!({"quality": "perfect"})),
        p,
        "post",
        400,
        "bad_request",
        "quality must be fast, balanced or best, got 'perfect'",
    );
    expect_error(
        &with(json!({"quality": 3})),
        p,
        "post",
        400,
        "bad_request",
        "quality",
    );
    expect_error(
        &with(json!({"planner_params": {"no_such_field": 1}})),
        p,
        "post",
        400,
        "bad_request",
        "parameters of planner 'hybrid-astar'",
    );
    expect_error(
        &with(json!({"aircraft": {"airspeed_mps": -3.0}})),
        p,
        "post",
        400,
        "bad_request",
        "airspeed_mps",
    );
    expect_error(
        &with(json!({"aircraft": {"wings": 2}})),
        p,
        "post",
        400,
        "bad_request",
        "wings",
    );
    expect_error(
        &with(json!({"constraints": {"max_time_s": 1e9}})),
        p,
        "post",
        400,
        "bad_request",
        "max_time_s",
    );
    expect_error(
        &with(json!({"constraints": {"max_expansions": 0}})),
        p,
        "post",
        400,
        "bad_request",
        "max_expansions",
    );
    expect_error(
        &with(json!({"constraints": {"max_expansions": 1e30}})),
        p,
        "post",
        400,
        "bad_request",
        "invalid request body",
    );
    expect_error(
        &with(json!({"objective": "fastest"})),
        p,
        "post",
        400,
        "bad_request",
        "invalid request body",
    );
    expect_error(
        &with(json!({"colour": "red"})),
        p,
        "post",
        400,
        "bad_request",
        "colour",
    );
    expect_error(
        &with(json!({"start": [start[0], start[1], -5000.0]})),
        p,
        "post",
        400,
        "bad_request",
        "below terrain",
    );
    expect_error(
        &with(json!({"via": vec![start.clone(); 40]})),
        p,
        "post",
        400,
        "bad_request",
        "too many via-points",
    );
    expect_error(
        &with(json!({"no_fly": [[start, goal]]})),
        p,
        "post",
        400,
        "bad_request",
        "at least 3 vertices",
    );
    expect_error(
        &with(json!({"start_heading_deg": "north"})),
        p,
        "post",
        400,
        "bad_request",
        "invalid request body",
    );

    // A huge body is refused before it is parsed.
    let big = format!(
        "{{\"start\": [0, 0], \"goal\": [0, 0], \"via\": [{}]}}",
        vec!["[0.0, 0.0]"; 200_000].join(",")
    );
    let r = raw(&big, Some("application/json"));
    assert_eq!(r.status, 413, "{}", r.text());
    assert_eq!(r.json()["kind"], "too_large");
    let st = get(a, "/api/status").json();
    assert!(st["plans"]["rejected"].as_u64().unwrap() >= 15);
}

#[test]
fn no_route_is_a_422_with_a_clear_body() {
    let a = demo();
    let (start, goal) = suggested(a);
    let r = post_json(
        a,
        "/api/plan",
        &json!({"start": start, "goal": goal, "constraints": {"max_expansions": 3}}),
    );
    expect_error(
        &r,
        "/api/plan",
        "post",
        422,
        "no_route",
        "no route: search budget exhausted",
    );
    // A no-fly box around the goal leaves it unreachable (the goal itself is no-fly).
    let (gl, gn) = (goal[0].as_f64().unwrap(), goal[1].as_f64().unwrap());
    let d = 0.01;
    let boxed = json!([
        [gl - d, gn - d],
        [gl - d, gn + d],
        [gl + d, gn + d],
        [gl + d, gn - d]
    ]);
    let r = post_json(
        a,
        "/api/plan",
        &json!({"start": start, "goal": goal, "no_fly": [boxed]}),
    );
    assert!(r.status == 400 || r.status == 422, "{}", r.text());
    assert!(
        r.json()["error"].as_str().unwrap().contains("goal"),
        "{}",
        r.text()
    );
}

#[test]
fn via_points_and_no_fly_areas_shape_the_route() {
    let a = demo();
    let st = get(a, "/api/status").json();
    let b = &st["sources"][0]["bounds"];
    let (s, w, n, e) = (
        b[0].as_f64().unwrap(),
        b[1].as_f64().unwrap(),
        b[2].as_f64().unwrap(),
        b[3].as_f64().unwrap(),
    );
    let (dl, dn) = (n - s, e - w);
    let start = json!([s + 0.2 * dl, w + 0.2 * dn]);
    let goal = json!([s + 0.8 * dl, w + 0.8 * dn]);
    // The via-point: the valley point nearest to the off-line spot (0.6, 0.35) of the box.
    let valleys = get(a, "/api/valleys").json();
    let target = (s + 0.6 * dl, w + 0.35 * dn);
    let via = valleys["features"][0]["geometry"]["coordinates"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| (c[1].as_f64().unwrap(), c[0].as_f64().unwrap()))
        .min_by(|p, q| {
            let d = |p: &(f64, f64)| (p.0 - target.0).hypot(p.1 - target.1);
            d(p).total_cmp(&d(q))
        })
        .unwrap();
    let via = json!([via.0, via.1]);
    let r = post_json(
        a,
        "/api/plan",
        &json!({"start": start, "goal": goal, "via": [via]}),
    );
    assert_eq!(r.status, 200, "{}", r.text());
    let fc = r.json();
    let coords = fc["features"][0]["geometry"]["coordinates"]
        .as_array()
        .unwrap()
        .clone();
    let near = coords.iter().any(|c| {
        (c[1].as_f64().unwrap() - via[0].as_f64().unwrap()).abs() < 1e-3
            && (c[0].as_f64().unwrap() - via[1].as_f64().unwrap()).abs() < 1e-3
    });
    assert!(near, "the route passes the via-point");
    // The checker judges the joined route (a free-heading joint at the via-point may be flagged).
    let p = route_props(&fc);
    assert!(
        p["flyable"] == true || p["worst_violation"].is_string(),
        "{p}"
    );

    // A no-fly square on the straight line: no route sample inside it.
    let (cl, cn) = (s + 0.5 * dl, w + 0.5 * dn);
    let h = 0.08 * dl.min(dn);
    let square = json!([
        [cl - h, cn - h],
        [cl - h, cn + h],
        [cl + h, cn + h],
        [cl + h, cn - h]
    ]);
    let r = post_json(
        a,
        "/api/plan",
        &json!({"start": start, "goal": goal, "no_fly": [square]}),
    );
    assert_eq!(r.status, 200, "{}", r.text());
    let fc = r.json();
    for c in fc["features"][0]["geometry"]["coordinates"]
        .as_array()
        .unwrap()
    {
        let (lon, lat) = (c[0].as_f64().unwrap(), c[1].as_f64().unwrap());
        assert!(
            !((lat - cl).abs() < h * 0.9 && (lon - cn).abs() < h * 0.9),
            "sample {c} inside the no-fly square"
        );
    }
}

fn decode_png(b: &[u8]) -> (u32, u32, Vec<u8>) {
    let dec = png::Decoder::new(std::io::Cursor::new(b));
    let mut r = dec.read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size().unwrap()];
    let info = r.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgba);
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

fn lonlat_to_tile(lon: f64, lat: f64, z: u32) -> (f64, f64) {
    let n = f64::from(1u32 << z);
    let x = (lon + 180.0) / 360.0 * n;
    let lr = lat.to_radians();
    let y = (1.0 - (lr.tan() + 1.0 / lr.cos()).ln() / std::f64::consts::PI) / 2.0 * n;
    (x, y)
}

#[test]
fn tiles_encode_the_dem() {
    use thalweg::terrain::synthetic::{self, SyntheticParams};
    let a = demo();
    let terrain = synthetic::generate(&SyntheticParams::default()).unwrap();
    let (w, h) = terrain.extent();
    let (lat, lon) = terrain.to_latlon(w * 0.4, h * 0.6).unwrap();
    let z = 13;
    let (tx, ty) = lonlat_to_tile(lon, lat, z);
    let (x, y) = (tx.floor() as u32, ty.floor() as u32);
    let r = get(a, &format!("/tiles/terrain/{z}/{x}/{y}.png"));
    assert_eq!(r.status, 200);
    assert_eq!(r.header("content-type"), Some("image/png"));
    let first_terrain = r.body.clone();
    let (pw, ph, px) = decode_png(&r.body);
    assert_eq!((pw, ph), (256, 256));
    // Terrarium at a few pixels matches the terrain there.
    let mut checked = 0;
    for (fx, fy) in [(0.1, 0.1), (0.5, 0.5), (0.9, 0.3), (0.3, 0.8)] {
        let (col, row) = ((fx * 256.0) as usize, (fy * 256.0) as usize);
        let n = f64::from(1u32 << z);
        let plon = (f64::from(x) + (col as f64 + 0.5) / 256.0) / n * 360.0 - 180.0;
        let t =
            std::f64::consts::PI * (1.0 - 2.0 * (f64::from(y) + (row as f64 + 0.5) / 256.0) / n);
        let plat = t.sinh().atan().to_degrees();
        let (wx, wy) = terrain.from_latlon(plat, plon).unwrap();
        let Some(want) = terrain.elevation_at(wx, wy) else {
            continue;
        };
        let k = (row * 256 + col) * 4;
        let got = f64::from(px[k]) * 256.0 + f64::from(px[k + 1]) + f64::from(px[k + 2]) / 256.0
            - 32768.0;
        assert!(
            (got - want).abs() < 0.5,
            "pixel ({col}, {row}): {got} vs {want}"
        );
        checked += 1;
    }
    assert!(checked >= 3);
    for kind in ["hillshade", "relief"] {
        let r = get(a, &format!("/tiles/{kind}/{z}/{x}/{y}.png"));
        assert_eq!(r.status, 200, "{kind}");
        let (_, _, px) = decode_png(&r.body);
        let opaque = px.chunks(4).filter(|p| p[3] == 255).count();
        assert!(opaque > 256 * 256 / 2, "{kind}: {opaque} opaque pixels");
        let distinct: std::collections::HashSet<_> =
            px.chunks(4).map(|p| [p[0], p[1], p[2]]).collect();
        assert!(distinct.len() > 20, "{kind}: shading varies");
    }
    // Far from the terrain: transparent.
    let r = get(a, "/tiles/hillshade/5/3/3.png");
    assert_eq!(r.status, 200);
    assert!(decode_png(&r.body).2.chunks(4).all(|p| p[3] == 0));
    // The cache answers the second time.
    let before = get(a, "/api/status").json()["tiles"]["hits"]
        .as_u64()
        .unwrap();
    let again = get(a, &format!("/tiles/terrain/{z}/{x}/{y}.png"));
    assert_eq!(again.body, first_terrain);
    let after = get(a, "/api/status").json()["tiles"]["hits"]
        .as_u64()
        .unwrap();
    assert!(after > before);
    let tp = "/tiles/{kind}/{z}/{x}/{y}.png";
    expect_error(
        &get(a, "/tiles/satellite/1/0/0.png"),
        tp,
        "get",
        400,
        "bad_request",
        "unknown tile kind",
    );
    expect_error(
        &get(a, "/tiles/terrain/23/0/0.png"),
        tp,
        "get",
        400,
        "bad_request",
        "deepest served zoom",
    );
    expect_error(
        &get(a, "/tiles/terrain/2/4/0.png"),
        tp,
        "get",
        400,
        "bad_request",
        "does not exist",
    );
    expect_error(
        &get(a, "/tiles/terrain/2/1/x.png"),
        tp,
        "get",
        400,
        "bad_request",
        "not a non-negative integer",
    );
    expect_error(
        &get(a, "/tiles/terrain/2/1/1.jpg"),
        tp,
        "get",
        400,
        "bad_request",
        "PNG",
    );
}

#[test]
fn valleys_and_profiles() {
    let a = demo();
    let all = get(a, "/api/valleys");
    assert_eq!(all.status, 200);
    let v = all.json();
    conforms("/api/valleys", "get", 200, "application/json", &v);
    let n_all = v["features"][0]["properties"]["points"].as_u64().unwrap();
    assert!(n_all > 100);
    let st = get(a, "/api/status").json();
    let b = &st["sources"][0]["bounds"];
    let (s, w, n, e) = (
        b[0].as_f64().unwrap(),
        b[1].as_f64().unwrap(),
        b[2].as_f64().unwrap(),
        b[3].as_f64().unwrap(),
    );
    let half = get(
        a,
        &format!("/api/valleys?bbox={s},{w},{},{e}", (s + n) / 2.0),
    )
    .json();
    let n_half = half["features"][0]["properties"]["points"]
        .as_u64()
        .unwrap();
    assert!(n_half > 0 && n_half < n_all, "{n_half} of {n_all}");
    for c in half["features"][0]["geometry"]["coordinates"]
        .as_array()
        .unwrap()
    {
        assert!(c[1].as_f64().unwrap() <= (s + n) / 2.0 + 1e-6);
    }
    let far = get(a, "/api/valleys?bbox=40,10,41,11").json();
    assert_eq!(far["features"].as_array().unwrap().len(), 0);
    // The thalwegs: polylines whose vertices are valley points, cut at the box.
    let th = get(a, "/api/thalwegs");
    assert_eq!(th.status, 200);
    let th = th.json();
    conforms("/api/thalwegs", "get", 200, "application/json", &th);
    let pts: Vec<&Value> = v["features"][0]["geometry"]["coordinates"]
        .as_array()
        .unwrap()
        .iter()
        .collect();
    let lines = th["features"][0]["geometry"]["coordinates"]
        .as_array()
        .unwrap();
    assert!(!lines.is_empty());
    for l in lines {
        for p in l.as_array().unwrap() {
            assert!(pts.contains(&p), "{p} is not a valley point");
        }
    }
    let th_half = get(
        a,
        &format!("/api/thalwegs?bbox={s},{w},{},{e}", (s + n) / 2.0),
    )
    .json();
    conforms("/api/thalwegs", "get", 200, "application/json", &th_half);
    for l in th_half["features"][0]["geometry"]["coordinates"]
        .as_array()
        .unwrap()
    {
        for c in l.as_array().unwrap() {
            assert!(c[1].as_f64().unwrap() <= (s + n) / 2.0 + 1e-6);
        }
    }
    expect_error(
        &get(a, "/api/thalwegs?bbox=1,2,3"),
        "/api/thalwegs",
        "get",
        400,
        "bad_request",
        "expected 4",
    );
    let vp = "/api/valleys";
    expect_error(
        &get(a, "/api/valleys?bbox=1,2,3"),
        vp,
        "get",
        400,
        "bad_request",
        "expected 4",
    );
    expect_error(
        &get(a, "/api/valleys?bbox=3,2,1,4"),
        vp,
        "get",
        400,
        "bad_request",
        "bbox",
    );

    let line = json!([
        [s + 0.2 * (n - s), w + 0.2 * (e - w), 900.0],
        [s + 0.7 * (n - s), w + 0.6 * (e - w), 1200.0]
    ]);
    let r = post_json(a, "/api/profile", &json!({ "line": line }));
    assert_eq!(r.status, 200, "{}", r.text());
    let p = r.json();
    conforms("/api/profile", "post", 200, "application/json", &p);
    let samples = p["samples"].as_array().unwrap();
    assert!(samples.len() > 20);
    let first = &samples[0];
    assert_eq!(first["alt_msl_m"].as_f64().unwrap(), 900.0);
    let last = samples.last().unwrap();
    assert!((last["s_m"].as_f64().unwrap() - p["length_m"].as_f64().unwrap()).abs() < 0.2);
    let r = post_json(a, "/api/profile", &json!({ "line": line, "step_m": 1e-9 }));
    assert_eq!(r.status, 200);
    assert!(
        r.json()["samples"].as_array().unwrap().len() <= 20_001,
        "sample count is bounded"
    );
    let pp = "/api/profile";
    expect_error(
        &post_json(a, pp, &json!({"line": [[s, w]]})),
        pp,
        "post",
        400,
        "bad_request",
        "2..=",
    );
    expect_error(
        &post_json(a, pp, &json!({"line": line, "step_m": -1})),
        pp,
        "post",
        400,
        "bad_request",
        "step_m",
    );
    expect_error(
        &post_json(a, pp, &json!({"line": [[40, 10], [41, 11]]})),
        pp,
        "post",
        400,
        "bad_request",
        "off the map",
    );
}

#[test]
fn concurrent_plans_queue_or_get_503() {
    // One slot, no queue: of simultaneous plans, the excess is refused with Retry-After.
    let srv = start(
        Vec::new(),
        Limits {
            plan_slots: 1,
            plan_queue: 0,
            ..no_rate_limit()
        },
    );
    let a = srv.addr();
    let (start_p, goal_p) = suggested(a);
    let body = json!({"start": start_p, "goal": goal_p, "planner": "dijkstra-valley"});
    let results: Vec<(u16, Option<String>)> = std::thread::scope(|s| {
        let hs: Vec<_> = (0..6)
            .map(|_| {
                s.spawn(|| {
                    let r = post_json(a, "/api/plan", &body);
                    (r.status, r.header("retry-after").map(str::to_string))
                })
            })
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    assert!(results.iter().any(|r| r.0 == 200), "{results:?}");
    for (status, retry) in &results {
        assert!(*status == 200 || *status == 503, "{results:?}");
        if *status == 503 {
            assert!(retry.is_some(), "503 carries Retry-After");
        }
    }
    // With a queue, every one of 8 simultaneous plans is served.
    let srv2 = start(
        Vec::new(),
        Limits {
            plan_slots: 2,
            plan_queue: 16,
            ..no_rate_limit()
        },
    );
    let b = srv2.addr();
    let codes: Vec<u16> = std::thread::scope(|s| {
        let hs: Vec<_> = (0..8)
            .map(|_| s.spawn(|| post_json(b, "/api/plan", &body).status))
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    assert!(codes.iter().all(|&c| c == 200), "{codes:?}");
    let st = get(b, "/api/status").json();
    assert_eq!(st["plans"]["ok"], 8);
    assert_eq!(st["plans"]["in_flight"], 0);
    srv.shutdown().unwrap();
    srv2.shutdown().unwrap();
}

#[test]
fn rate_limit_answers_429() {
    let srv = start(
        Vec::new(),
        Limits {
            rate_per_s: 0.5,
            rate_burst: 3.0,
            ..Limits::default()
        },
    );
    let a = srv.addr();
    let codes: Vec<u16> = (0..6).map(|_| get(a, "/api/status").status).collect();
    assert_eq!(&codes[..3], &[200, 200, 200], "{codes:?}");
    let r = get(a, "/api/status");
    expect_error(
        &r,
        "/api/plan",
        "post",
        429,
        "rate_limited",
        "too many requests",
    );
    assert!(r.header("retry-after").unwrap().parse::<u64>().unwrap() >= 1);
    // Tiles and the page are not rate limited.
    assert_eq!(get(a, "/").status, 200);
}

#[test]
fn graceful_shutdown_finishes_running_plans() {
    let srv = start(Vec::new(), no_rate_limit());
    let a = srv.addr();
    let (s, g) = suggested(a);
    let body = json!({"start": s, "goal": g, "planner": "dijkstra-valley"});
    let h = std::thread::spawn(move || post_json(a, "/api/plan", &body).status);
    let t = Instant::now();
    // Wait until the plan is running, then stop the server.
    while get(a, "/api/status").json()["plans"]["in_flight"] == 0
        && t.elapsed() < Duration::from_secs(20)
    {
        if h.is_finished() {
            break;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    srv.shutdown().unwrap();
    assert_eq!(h.join().unwrap(), 200, "the running plan finished");
    assert!(TcpStream::connect(a).is_err(), "the listener is closed");
}

#[test]
fn real_dem_replans_reuse_the_workspace() {
    let Some(path) = crate::it::common::dem("karakoram_baltoro_srtm3.tif") else {
        return;
    };
    // A small workspace limit forces a coarse overview plus cropped planning workspaces (LRU).
    // The curvature detector (the default until issue 13 item 6): with the combined default
    // this plan takes 1.0 M expansions instead of 0.27 M (22 s instead of 4 s alone, over the
    // 30 s plan limit under a loaded test run; docs/VALLEYS.md).
    let srv = Server::start(
        ServeConfig {
            sources: vec![SourceSpec::File { path, crs: None }],
            bind: SocketAddr::from(([127, 0, 0, 1], 0)),
            limits: Limits {
                max_workspace_cells: 200_000,
                ..no_rate_limit()
            },
            valley: thalweg::valley::ValleyParams {
                method: thalweg::valley::Method::Curvature,
                ..Default::default()
            },
        },
        &mut NoProgress,
    )
    .expect("server starts");
    let a = srv.addr();
    let st = get(a, "/api/status").json();
    conforms("/api/status", "get", 200, "application/json", &st);
    assert_eq!(st["sources"][0]["full_resolution"], false);
    let body = json!({"start": [35.65750, 76.09333], "goal": [35.66917, 76.30000]});
    let r1 = post_json(a, "/api/plan", &body);
    assert_eq!(r1.status, 200, "{}", r1.text());
    assert_eq!(r1.header("x-workspace"), Some("built"));
    let p = route_props(&r1.json()).clone();
    assert_eq!(p["flyable"], true, "{p}");
    let body2 = json!({"start": [35.65900, 76.10000], "goal": [35.66917, 76.30000]});
    let r2 = post_json(a, "/api/plan", &body2);
    assert_eq!(r2.status, 200, "{}", r2.text());
    assert_eq!(
        r2.header("x-workspace"),
        Some("cached"),
        "a re-plan in the loaded area reuses it"
    );
    let st = get(a, "/api/status").json();
    assert_eq!(st["workspaces"]["built"], 1);
    // Too large an area for the limit is a clear 400.
    let far = json!({"start": [35.58, 76.06], "goal": [35.92, 76.75]});
    expect_error(
        &post_json(a, "/api/plan", &far),
        "/api/plan",
        "post",
        400,
        "bad_request",
        "exceeds the server's workspace limit",
    );
    srv.shutdown().unwrap();
}

#[test]
fn replans_with_cached_preprocessing_equal_fresh_plans() {
    // Server A plans from s1, then from a dragged start s2 (and s1 again) to the same goal,
    // reusing the goal's cost-to-go (and the guide, when the start block repeats); a fresh
    // server B plans each from scratch. The routes must be identical.
    let a = start(Vec::new(), no_rate_limit());
    let (s, g) = suggested(a.addr());
    let (lat, lon) = (s[0].as_f64().unwrap(), s[1].as_f64().unwrap());
    let starts = [
        json!([lat, lon]),
        json!([lat + 0.004, lon + 0.003]),
        json!([lat - 0.003, lon + 0.006]),
        json!([lat, lon]),
    ];
    let geometry = |r: &Resp| {
        assert_eq!(r.status, 200, "{}", r.text());
        let v = r.json();
        let f = &v["features"][0];
        let p = &f["properties"];
        (
            f["geometry"].clone(),
            p["length_m"].clone(),
            p["expanded_nodes"].clone(),
            p["flyable"].clone(),
        )
    };
    let mut reused = Vec::new();
    for st in &starts {
        reused.push(geometry(&post_json(
            a.addr(),
            "/api/plan",
            &json!({"start": st, "goal": g}),
        )));
    }
    a.shutdown().unwrap();
    for (st, want) in starts.iter().zip(&reused) {
        let b = start(Vec::new(), no_rate_limit());
        let fresh = geometry(&post_json(
            b.addr(),
            "/api/plan",
            &json!({"start": st, "goal": g}),
        ));
        b.shutdown().unwrap();
        assert_eq!(&fresh, want, "start {st}");
    }
    assert_eq!(reused[0], reused[3]);
}

/// A server for the measurements: the one at `THALWEG_SERVE_ADDR` (e.g. a release build of
/// `thalweg serve`), else one started in-process.
fn measured_server(sources: Vec<SourceSpec>, limits: Limits) -> (SocketAddr, Option<Server>) {
    match std::env::var("THALWEG_SERVE_ADDR") {
        Ok(a) if !a.is_empty() => (a.parse().expect("THALWEG_SERVE_ADDR is HOST:PORT"), None),
        _ => {
            let s = start(sources, limits);
            (s.addr(), Some(s))
        }
    }
}

/// The load test: a bounded burst of plan requests on loopback. Run with
/// `cargo test --release --test tests serve::load_burst -- --ignored --nocapture`.
#[test]
#[ignore = "load test: run explicitly in release mode"]
fn load_burst() {
    let total: usize = std::env::var("THALWEG_LOAD_REQUESTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(200);
    let conc: usize = std::env::var("THALWEG_LOAD_CONCURRENCY")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(8);
    let (a, srv) = measured_server(
        Vec::new(),
        Limits {
            plan_queue: 64,
            ..no_rate_limit()
        },
    );
    let (s, g) = suggested(a);
    let st = get(a, "/api/status").json();
    let b = &st["sources"][0]["bounds"];
    let (bs, bw, bn, be) = (
        b[0].as_f64().unwrap(),
        b[1].as_f64().unwrap(),
        b[2].as_f64().unwrap(),
        b[3].as_f64().unwrap(),
    );
    let next = std::sync::atomic::AtomicUsize::new(0);
    let t0 = Instant::now();
    let lat: Vec<(u16, f64)> = std::thread::scope(|sc| {
        let hs: Vec<_> = (0..conc)
            .map(|_| {
                sc.spawn(|| {
                    let mut out = Vec::new();
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        if i >= total {
                            break;
                        }
                        // Vary the start a little along the valley network: every plan is a search.
                        let f = (i % 10) as f64 / 10.0;
                        let start = if i % 2 == 0 {
                            s.clone()
                        } else {
                            json!([bs + (0.25 + 0.3 * f) * (bn - bs), bw + 0.3 * (be - bw)])
                        };
                        let t = Instant::now();
                        let r = post_json(a, "/api/plan", &json!({"start": start, "goal": g}));
                        out.push((r.status, t.elapsed().as_secs_f64() * 1e3));
                    }
                    out
                })
            })
            .collect();
        hs.into_iter().flat_map(|h| h.join().unwrap()).collect()
    });
    let wall = t0.elapsed().as_secs_f64();
    let mut ms: Vec<f64> = lat.iter().map(|l| l.1).collect();
    ms.sort_by(f64::total_cmp);
    let q = |p: f64| ms[((ms.len() - 1) as f64 * p).round() as usize];
    let ok = lat.iter().filter(|l| l.0 == 200).count();
    let no_route = lat.iter().filter(|l| l.0 == 422).count();
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let mem = |k: &str| {
        status
            .lines()
            .find(|l| l.starts_with(k))
            .unwrap_or("")
            .to_string()
    };
    println!(
        "load: {total} plans, {conc} concurrent: {ok} ok, {no_route} no route, {} other; p50 {:.1} ms, p90 {:.1} ms, p99 {:.1} ms, max {:.1} ms; {:.1} plans/s; {} / {}",
        total - ok - no_route,
        q(0.5),
        q(0.9),
        q(0.99),
        ms[ms.len() - 1],
        total as f64 / wall,
        mem("VmHWM"),
        mem("VmRSS")
    );
    assert_eq!(ok + no_route, total, "no failures under the burst");
    if let Some(srv) = srv {
        srv.shutdown().unwrap();
    }
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// Re-plan latency in a loaded area (Baltoro, ~40 and ~52 km routes) and tile latency, cold and
/// warm. Run with `cargo test --release --test tests serve::latency -- --ignored --nocapture`.
#[test]
#[ignore = "measurement: run explicitly in release mode"]
fn latency() {
    let Some(path) = crate::it::common::dem("karakoram_baltoro_srtm3.tif") else {
        return;
    };
    let (a, srv) = measured_server(vec![SourceSpec::File { path, crs: None }], no_rate_limit());
    let reps = 11;
    for (name, mode, start, goal, quality) in [
        ("baltoro-trunk", [35.65750, 76.09333], [35.73833, 76.51917]),
        (
            "across-the-divide",
            [35.71250, 76.20833],
            [35.86917, 76.74917],
        ),
    ]
    .into_iter()
    .flat_map(|(n, s, g)| [(n, "nudged", s, g), (n, "dragged", s, g)])
    .flat_map(|(n, m, s, g)| [(n, m, s, g, "balanced"), (n, m, s, g, "fast")])
    {
        let mut client = Vec::new();
        let mut server = Vec::new();
        let mut pre = Vec::new();
        let mut length = 0.0;
        for i in 0..reps {
            // Nudged: the start moves by up to ~90 m (every request a new search, mostly in
            // the same guide block); dragged: by 330 m more each time (a new guide block every
            // request, the goal's cost-to-go still reused).
            let d = if mode == "nudged" {
                0.0002 * (i % 5) as f64
            } else {
                0.003 * i as f64
            };
            let body = json!({"start": [start[0] + d, start[1]], "goal": goal, "quality": quality});
            let t = Instant::now();
            let r = post_json(a, "/api/plan", &body);
            client.push(t.elapsed().as_secs_f64() * 1e3);
            assert_eq!(r.status, 200, "{}", r.text());
            assert_eq!(r.header("x-workspace"), Some("cached"));
            server.push(r.header("x-plan-ms").unwrap().parse::<f64>().unwrap());
            let v = r.json();
            length = route_props(&v)["length_m"].as_f64().unwrap();
            let p = route_props(&v);
            pre.push(p["preprocess_time_s"].as_f64().unwrap() * 1e3);
            if i == 0 {
                println!(
                    "{name} ({mode}, {quality}), first request: {:.1} km flown, search {:.1} ms + preprocessing {:.1} ms (planner's own timers)",
                    length / 1e3,
                    p["plan_time_s"].as_f64().unwrap() * 1e3,
                    p["preprocess_time_s"].as_f64().unwrap() * 1e3
                );
            }
        }
        println!(
            "{name} ({mode}, {quality}): re-plan ({reps} runs, {:.1} km): client p50 {:.1} ms (min {:.1}), server p50 {:.1} ms, preprocessing p50 {:.1} ms",
            length / 1e3,
            median(&mut client),
            client.iter().cloned().fold(f64::INFINITY, f64::min),
            median(&mut server),
            median(&mut pre)
        );
    }
    // Tiles: 64 distinct z11..z13 tiles over the workspace, cold then warm (cached).
    let st = get(a, "/api/status").json();
    let b = &st["sources"][0]["bounds"];
    let (s, w, n, e) = (
        b[0].as_f64().unwrap(),
        b[1].as_f64().unwrap(),
        b[2].as_f64().unwrap(),
        b[3].as_f64().unwrap(),
    );
    let mut tiles = Vec::new();
    for z in [11u32, 12, 13] {
        let (x0, y0) = lonlat_to_tile(w, n, z);
        let (x1, y1) = lonlat_to_tile(e, s, z);
        for x in x0 as u32..=x1 as u32 {
            for y in y0 as u32..=y1 as u32 {
                for kind in ["relief", "terrain"] {
                    if tiles.len() < 64 {
                        tiles.push(format!("/tiles/{kind}/{z}/{x}/{y}.png"));
                    }
                }
            }
        }
    }
    let mut cold = Vec::new();
    for t in &tiles {
        let t0 = Instant::now();
        assert_eq!(get(a, t).status, 200);
        cold.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    let mut warm = Vec::new();
    for _ in 0..5 {
        for t in &tiles {
            let t0 = Instant::now();
            assert_eq!(get(a, t).status, 200);
            warm.push(t0.elapsed().as_secs_f64() * 1e3);
        }
    }
    println!(
        "tiles ({} distinct): cold p50 {:.1} ms p90 {:.1} ms; warm ({} requests) p50 {:.2} ms p99 {:.2} ms",
        tiles.len(),
        quantile(&mut cold, 0.5),
        quantile(&mut cold, 0.9),
        warm.len(),
        quantile(&mut warm, 0.5),
        quantile(&mut warm, 0.99)
    );
    if let Some(srv) = srv {
        srv.shutdown().unwrap();
    }
}

/// A point `frac` of the way along the route of a plan answer, as `[lat, lon]`.
fn along(fc: &Value, frac: f64) -> Value {
    let c = fc["features"][0]["geometry"]["coordinates"]
        .as_array()
        .unwrap();
    let p = &c[((c.len() - 1) as f64 * frac).round() as usize];
    json!([p[1], p[0]])
}

#[test]
fn threats_are_planned_around_reported_and_their_masking_kept() {
    let a = start(Vec::new(), no_rate_limit());
    let addr = a.addr();
    let (s, g) = suggested(addr);
    let plan = |extra: Value| {
        let mut b = json!({ "start": s, "goal": g });
        for (k, v) in extra.as_object().unwrap() {
            b[k] = v.clone();
        }
        post_json(addr, "/api/plan", &b)
    };
    let blind = plan(json!({}));
    assert_eq!(blind.status, 200, "{}", blind.text());
    let blind = blind.json();
    assert!(route_props(&blind)["exposure"].is_null());
    assert!(route_props(&blind).get("seen_by").is_none());
    // An observer 30 m above the ground on the threat-blind route, 40 % along it.
    let threat = json!({"position": along(&blind, 0.4), "height_agl_m": 30.0, "range_km": 4.0, "name": "ridge radar"});
    let exposure_of = |r: &Resp| {
        assert_eq!(r.status, 200, "{}", r.text());
        let v = r.json();
        conforms("/api/plan", "post", 200, "application/geo+json", &v);
        v
    };
    // Weight 0: the same route as without threats, with its exposure measured.
    let r0 = plan(json!({"threats": [threat], "w_exposure": 0.0}));
    assert_eq!(r0.header("x-masking"), Some("1 threats, 1 computed"));
    let v0 = exposure_of(&r0);
    assert_eq!(
        v0["features"][0]["geometry"], blind["features"][0]["geometry"],
        "threats of no weight do not move the route"
    );
    let p0 = route_props(&v0);
    let e0 = &p0["exposure"];
    assert_eq!(e0["per_threat"][0]["threat"], "ridge radar", "{e0}");
    let exposed0 = e0["total"]["exposed_length_m"].as_f64().unwrap();
    assert!(exposed0 > 0.0, "the observer on the route sees it: {e0}");
    assert!(e0["total"]["longest_exposure_s"].as_f64().unwrap() > 0.0);
    let seen = p0["seen_by"].as_array().unwrap();
    let coords = v0["features"][0]["geometry"]["coordinates"]
        .as_array()
        .unwrap();
    assert_eq!(seen.len(), coords.len());
    assert!(seen.iter().any(|v| v.as_u64() == Some(1)));
    assert!(seen.iter().all(|v| v.as_u64().unwrap() <= 1));
    // The default weight: the masking field is kept (a search only), less exposure.
    let r1 = plan(json!({"threats": [threat]}));
    assert_eq!(
        r1.header("x-masking"),
        Some("1 threats, 0 computed"),
        "a re-plan with the same threat reuses its masking field"
    );
    let v1 = exposure_of(&r1);
    let exposed1 = route_props(&v1)["exposure"]["total"]["exposed_length_m"]
        .as_f64()
        .unwrap();
    assert!(exposed1 <= exposed0 + 1e-6, "{exposed1} vs {exposed0}");
    // The same threat as GeoJSON (as `--threats FILE`), with a second one: one more field.
    let pos = along(&blind, 0.4);
    let fc = json!({"type": "FeatureCollection", "features": [
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": [pos[1], pos[0]]},
         "properties": {"height_agl_m": 30.0, "range_km": 4.0, "weight": 2.0}},
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": [along(&blind, 0.7)[1], along(&blind, 0.7)[0]]},
         "properties": {"name": "post"}}
    ]});
    let r2 = plan(json!({"threats": fc}));
    assert_eq!(r2.header("x-masking"), Some("2 threats, 1 computed"));
    let v2 = exposure_of(&r2);
    let per = &route_props(&v2)["exposure"]["per_threat"];
    assert_eq!(
        (per[0]["threat"].as_str(), per[1]["threat"].as_str()),
        (Some("T1"), Some("post"))
    );
    let st = get(addr, "/api/status").json();
    conforms("/api/status", "get", 200, "application/json", &st);
    assert_eq!(st["masking"]["fields"], 2, "{st}");
    // The CSV export has the per-sample seen_by column.
    let id = r1.header("x-route-id").unwrap().to_string();
    let csv = get(addr, &format!("/api/routes/{id}/csv")).text();
    let prof = get(addr, &format!("/api/routes/{id}/profile")).json();
    conforms(
        "/api/routes/{id}/{format}",
        "get",
        200,
        "application/json",
        &prof,
    );
    assert!(
        prof["samples"]
            .as_array()
            .unwrap()
            .iter()
            .all(|s| s["seen_by"].is_u64())
    );
    let header = csv.lines().find(|l| !l.starts_with('#')).unwrap();
    assert!(header.ends_with(",seen_by"), "{header}");
    // A hard constraint that cannot hold: the start itself is seen.
    let at_start = json!([{"position": s, "height_agl_m": 20.0, "range_km": 5.0}]);
    expect_error(
        &plan(json!({"threats": at_start, "avoid_detection": true})),
        "/api/plan",
        "post",
        422,
        "no_route",
        "detection cannot be avoided",
    );
    a.shutdown().unwrap();
}

#[test]
fn bad_threats_are_4xx_naming_the_field() {
    let a = demo();
    let (s, g) = suggested(a);
    let p = "/api/plan";
    let with = |extra: Value| {
        let mut b = json!({ "start": s, "goal": g });
        for (k, v) in extra.as_object().unwrap() {
            b[k] = v.clone();
        }
        post_json(a, p, &b)
    };
    let on = s.clone();
    let cases = [
        (json!({"threats": 5}), "threats must be an array"),
        (
            json!({"threats": [{"height_agl_m": 10}]}),
            "threats[0]: missing field `position`",
        ),
        (
            json!({"threats": [{"position": [1.0]}]}),
            "threats[0].position must be [lat, lon]",
        ),
        (
            json!({"threats": [{"position": on, "color": "red"}]}),
            "threats[0]: unknown field `color`",
        ),
        (
            json!({"threats": [{"position": on}, {"position": on, "range_km": 5000.0}]}),
            "threats[1]: invalid threat: 'T2': range 5000 km",
        ),
        (
            json!({"threats": [{"position": on, "height_agl_m": -3.0}]}),
            "height above ground -3 m",
        ),
        (
            json!({"threats": [{"position": on, "weight": -1.0}]}),
            "weight -1",
        ),
        (
            json!({"threats": [{"position": [95.0, 0.0]}]}),
            "latitude 95",
        ),
        (
            json!({"threats": [{"position": [0.0, 0.0]}]}),
            "threats[0] 'T1' (0, 0) is off the map",
        ),
        (
            json!({"threats": [{"position": on, "name": "x".repeat(101)}]}),
            "threats[0]: the name has 101 characters",
        ),
        (
            json!({"threats": (0..17).map(|_| json!({"position": on})).collect::<Vec<_>>()}),
            "too many threats: 17 (limit 16)",
        ),
        (
            json!({"threats": {"type": "FeatureCollection", "features": [{"type": "Feature", "geometry": {"type": "LineString", "coordinates": []}}]}}),
            "threats: invalid threat: feature 0: geometry must be a Point",
        ),
        (
            json!({"avoid_detection": true}),
            "avoid_detection needs threats",
        ),
        (
            json!({"threats": [{"position": on}], "w_exposure": -2.0}),
            "w_exposure must be a finite number >= 0, got -2",
        ),
        (json!({"avoid_detection": "yes"}), "invalid request body"),
    ];
    for (extra, needle) in cases {
        expect_error(&with(extra), p, "post", 400, "bad_request", needle);
    }
}

/// A server on `sources` with the curvature detector and a workspace cell limit.
fn source_server(sources: Vec<SourceSpec>, max_cells: usize) -> Server {
    Server::start(
        ServeConfig {
            sources,
            bind: SocketAddr::from(([127, 0, 0, 1], 0)),
            limits: Limits {
                max_workspace_cells: max_cells,
                ..no_rate_limit()
            },
            valley: thalweg::valley::ValleyParams {
                method: thalweg::valley::Method::Curvature,
                ..Default::default()
            },
        },
        &mut NoProgress,
    )
    .expect("server starts")
}

#[test]
fn vrt_folder_and_cog_sources_serve_and_plan_as_the_file() {
    let Some(path) = crate::it::common::dem("S33W070.hgt") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let dem = thalweg::dem::open(&path).unwrap();
    // Two pieces sharing a column (as adjacent tiles share their edge), a VRT of them, and a COG.
    let (w, h) = (dem.elevation.width(), dem.elevation.height());
    let pieces = tmp.path().join("pieces");
    std::fs::create_dir_all(&pieces).unwrap();
    let t = dem.transform.0;
    let mut vrt_sources = Vec::new();
    for (i, (c0, c1)) in [(0, 601), (600, w)].into_iter().enumerate() {
        let g = thalweg::grid::Grid::from_fn(c1 - c0, h, |c, r| *dem.elevation.at(c0 + c, r));
        let pt = thalweg::grid::GeoTransform::north_up(t[0] + c0 as f64 * t[1], t[3], t[1], -t[5]);
        let p = pieces.join(format!("half_{i}.tif"));
        thalweg::dem::write_geotiff(&p, &g, &pt, dem.crs.as_ref(), Some(-32768.0)).unwrap();
        vrt_sources.push((
            format!("pieces/half_{i}.tif"),
            true,
            [0, 0, c1 - c0, h],
            [c0, 0, c1 - c0, h],
        ));
    }
    let vrt = tmp.path().join("halves.vrt");
    let xml = thalweg::source::vrt::to_xml(
        w,
        h,
        &dem.transform,
        Some(4326),
        Some(-32768.0),
        &vrt_sources,
    );
    std::fs::write(&vrt, xml).unwrap();
    let cog = tmp.path().join("tile.tif");
    crate::it::sources::write_cog_of(&dem, &cog);
    let http = crate::it::sources::RangeServer::start(std::fs::read(&cog).unwrap());
    let inputs = |inputs: Vec<std::path::PathBuf>| SourceSpec::Inputs {
        inputs,
        crs: None,
        remote: thalweg::source::SourceOptions::default(),
    };
    // A route across the pieces' shared column (lon -69.5).
    let body = json!({"start": [-32.45, -69.56], "goal": [-32.56, -69.43]});
    let planned = |srv: &Server, kind: &str, native: bool| {
        let st = get(srv.addr(), "/api/status").json();
        conforms("/api/status", "get", 200, "application/json", &st);
        let s = &st["sources"][0];
        assert_eq!(s["kind"], kind, "{s}");
        assert_eq!(s["full_resolution"], native, "{s}");
        let r = post_json(srv.addr(), "/api/plan", &body);
        assert_eq!(r.status, 200, "{kind}: {}", r.text());
        let v = r.json();
        let f = &v["features"][0];
        (f["geometry"].clone(), f["properties"]["length_m"].clone())
    };
    // Whole-tile workspaces: the file, the VRT of the halves, the COG over HTTP.
    let file = source_server(vec![inputs(vec![path.clone()])], 6_000_000);
    let want = planned(&file, "file", true);
    file.shutdown().unwrap();
    let srv = source_server(vec![inputs(vec![vrt.clone()])], 6_000_000);
    assert_eq!(
        planned(&srv, "vrt", true),
        want,
        "the VRT plans as the file"
    );
    srv.shutdown().unwrap();
    let srv = source_server(vec![inputs(vec![http.url("cog.tif")])], 6_000_000);
    assert_eq!(
        planned(&srv, "cog", true),
        want,
        "the COG plans as the file"
    );
    srv.shutdown().unwrap();
    // A cell limit below the tile: an overview plus workspaces cropped from the source, read
    // window by window; the folder of the halves (one mosaic) plans as the file.
    let file = source_server(vec![inputs(vec![path.clone()])], 400_000);
    let want = planned(&file, "file", false);
    file.shutdown().unwrap();
    let srv = source_server(vec![inputs(vec![pieces.clone()])], 400_000);
    assert_eq!(
        planned(&srv, "mosaic", false),
        want,
        "the folder plans as the file"
    );
    let again = post_json(
        srv.addr(),
        "/api/plan",
        &json!({"start": [-32.46, -69.55], "goal": [-32.56, -69.43]}),
    );
    assert_eq!(again.status, 200, "{}", again.text());
    assert_eq!(again.header("x-workspace"), Some("cached"));
    srv.shutdown().unwrap();
    // The two halves named as files, with `--mosaic`'s spec: one source.
    let halves: Vec<_> = (0..2)
        .map(|i| pieces.join(format!("half_{i}.tif")))
        .collect();
    let srv = source_server(vec![inputs(halves)], 6_000_000);
    let st = get(srv.addr(), "/api/status").json();
    assert_eq!(st["sources"].as_array().unwrap().len(), 1);
    assert_eq!(st["sources"][0]["name"], "half_0+1");
    srv.shutdown().unwrap();
}

/// Re-plan latency with threats on S33W070 (release, ignored): interleaved, a nudged start
/// with the same threats and weight (masking fields and the exposure-aware cost-to-go reused)
/// against the same with a weight changed in its last bits each time (masking fields reused,
/// the cost-to-go rebuilt: what every threat re-plan did before the cost-to-go was cached
/// with threats). Run with
/// `cargo test --release --test tests serve::latency_with_threats -- --ignored --nocapture`.
#[test]
#[ignore = "measurement: run explicitly in release mode"]
fn latency_with_threats() {
    let Some(path) = crate::it::common::dem("S33W070.hgt") else {
        return;
    };
    let (a, srv) = measured_server(vec![SourceSpec::File { path, crs: None }], no_rate_limit());
    let (start, goal) = ([-32.80, -69.40], [-32.90, -69.25]);
    let threats = json!([
        {"position": [-32.84, -69.36], "height_agl_m": 10.0, "range_km": 15.0},
        {"position": [-32.88, -69.30], "height_agl_m": 10.0, "range_km": 15.0}
    ]);
    let first = post_json(
        a,
        "/api/plan",
        &json!({"start": start, "goal": goal, "threats": threats}),
    );
    assert_eq!(first.status, 200, "{}", first.text());
    println!(
        "first plan with 2 threats: {} ms ({})",
        first.header("x-plan-ms").unwrap(),
        first.header("x-masking").unwrap()
    );
    let reps = 9;
    let (mut reused, mut rebuilt) = (Vec::new(), Vec::new());
    let (mut pre_reused, mut pre_rebuilt) = (Vec::new(), Vec::new());
    for i in 0..reps {
        let d = 0.0002 * (i % 5) as f64;
        for rebuild in [false, true] {
            let w = if rebuild {
                5.0 + 1e-9 * (i + 1) as f64
            } else {
                5.0
            };
            let body = json!({"start": [start[0] + d, start[1]], "goal": goal, "threats": threats, "w_exposure": w});
            let t = Instant::now();
            let r = post_json(a, "/api/plan", &body);
            let ms = t.elapsed().as_secs_f64() * 1e3;
            assert_eq!(r.status, 200, "{}", r.text());
            assert_eq!(r.header("x-masking"), Some("2 threats, 0 computed"));
            let pre = route_props(&r.json())["preprocess_time_s"]
                .as_f64()
                .unwrap()
                * 1e3;
            if rebuild {
                rebuilt.push(ms);
                pre_rebuilt.push(pre);
            } else {
                reused.push(ms);
                pre_reused.push(pre);
            }
        }
    }
    println!(
        "re-plan with 2 threats ({reps} runs each, interleaved): cost-to-go reused: client p50 {:.1} ms (preprocessing p50 {:.1} ms); rebuilt: client p50 {:.1} ms (preprocessing p50 {:.1} ms)",
        median(&mut reused),
        median(&mut pre_reused),
        median(&mut rebuilt),
        median(&mut pre_rebuilt)
    );
    if let Some(srv) = srv {
        srv.shutdown().unwrap();
    }
}

/// `/api/plan` delivers what `thalweg plan` does after the search: a reduced mission with its
/// guarantee, per-leg airspeeds and holds from `Stop` objects (checked on the DEM), flight
/// times, and autopilot exports that carry them; previews skip the reduction and their
/// autopilot exports are refused.
#[test]
fn plans_are_reduced_missions_with_legs_airspeeds_and_holds() {
    let a = demo();
    let (start, goal) = suggested(a);
    // The suggested pair's route does not reduce (docs/MISSIONS.md, "One pipeline after the
    // search"); the pair up to three quarters of its route does.
    let full = post_json(a, "/api/plan", &json!({ "start": start, "goal": goal }));
    assert_eq!(full.status, 200, "{}", full.text());
    let goal = along(&full.json(), 0.75);
    let (allow, tol) = (0.0, 25.0);
    let plain = post_json(
        a,
        "/api/plan",
        &json!({ "start": start, "goal": goal, "waypoint_climb_allowance_m": allow,
                 "waypoint_tolerance_m": tol }),
    );
    assert_eq!(plain.status, 200, "{}", plain.text());
    let fc = plain.json();
    conforms("/api/plan", "post", 200, "application/geo+json", &fc);
    let p = route_props(&fc);
    let m = &p["mission"];
    assert!(m.is_object(), "a reduced mission: {p}");
    let n = m["waypoints"].as_u64().unwrap() as usize;
    let wp_features = fc["features"].as_array().unwrap().len() - 1;
    assert_eq!(n, wp_features, "the waypoint features are the mission's");
    assert!(
        m["max_horizontal_deviation_m"].as_f64().unwrap() <= m["tolerance_m"].as_f64().unwrap()
    );
    assert!(p["flight_time_s"].as_f64().unwrap() > 0.0);
    let id = plain.header("x-route-id").unwrap().to_string();
    let items = |id: &str| -> Vec<Value> {
        let e = get(a, &format!("/api/routes/{id}/plan"));
        assert_eq!(e.status, 200, "{}", e.text());
        e.json()["mission"]["items"].as_array().unwrap().clone()
    };
    // The .plan holds the reduced mission, not the planner's dense waypoints.
    let plain_items = items(&id);
    assert!(
        plain_items.len() <= n + 2,
        "{} items for {n} waypoints",
        plain_items.len()
    );

    // A via-point on the route, 150 m above it, given as a Stop: the second leg 1.3 times as
    // fast, a 45 s hold there.
    let via = along(&fc, 0.5);
    let coords = fc["features"][0]["geometry"]["coordinates"]
        .as_array()
        .unwrap();
    let alt = coords[(coords.len() - 1) / 2][2].as_f64().unwrap() + 150.0;
    let v0 = p["aircraft"]["airspeed_mps"].as_f64().unwrap();
    let stop = json!({"lat": via[0], "lon": via[1], "alt_m": alt, "airspeed_mps": 1.3 * v0, "hold_s": 45.0});
    let r = post_json(
        a,
        "/api/plan",
        &json!({"start": start, "goal": goal, "via": [stop], "departure": "2026-12-24T08:00:00Z",
                "waypoint_climb_allowance_m": allow, "waypoint_tolerance_m": tol}),
    );
    assert_eq!(r.status, 200, "{}", r.text());
    let fc2 = r.json();
    conforms("/api/plan", "post", 200, "application/geo+json", &fc2);
    let p2 = route_props(&fc2);
    let legs = p2["legs"].as_array().unwrap();
    assert_eq!(legs.len(), 2, "{p2}");
    assert_eq!(legs[0]["airspeed_mps"].as_f64().unwrap(), v0);
    assert!((legs[1]["airspeed_mps"].as_f64().unwrap() - 1.3 * v0).abs() < 1e-9);
    assert_eq!(legs[0]["hold_s"].as_f64(), Some(45.0));
    let total: f64 = legs
        .iter()
        .map(|l| l["flight_time_s"].as_f64().unwrap())
        .sum();
    assert!((total - p2["flight_time_s"].as_f64().unwrap()).abs() < 1e-6 * total.max(1.0));
    assert!(legs[0]["flight_time_s"].as_f64().unwrap() > 45.0);
    assert_eq!(p2["departure"], "2026-12-24T08:00:00.000Z");
    let acts = p2["actions"].as_array().unwrap();
    let at_via = acts
        .iter()
        .find(|x| x["hold"].is_object())
        .expect("a hold action");
    assert_eq!(at_via["hold"]["time_s"].as_f64(), Some(45.0));
    assert!((at_via["airspeed_mps"].as_f64().unwrap() - 1.3 * v0).abs() < 1e-9);
    let id2 = r.header("x-route-id").unwrap().to_string();
    eprintln!(
        "mission with a hold: flyable {}, {} waypoints, {}",
        p2["flyable"], p2["mission"]["waypoints"], p2["worst_violation"]
    );
    if p2["flyable"] == true {
        // NAV_LOITER_TIME (19) and DO_CHANGE_SPEED (178) in the autopilot missions.
        let cmds: Vec<u64> = items(&id2)
            .iter()
            .filter_map(|i| i["command"].as_u64())
            .collect();
        assert!(cmds.contains(&19) && cmds.contains(&178), "{cmds:?}");
        let w = get(a, &format!("/api/routes/{id2}/waypoints"));
        assert_eq!(w.status, 200, "{}", w.text());
        assert!(w.text().starts_with("QGC WPL 110"));
    } else {
        // The hold's disk or the joint may not be flyable on this terrain: then it says so.
        assert!(p2["worst_violation"].is_string(), "{p2}");
    }

    // A preview: no reduction, and no autopilot mission from it.
    let r = post_json(
        a,
        "/api/plan",
        &json!({"start": start, "goal": goal, "quality": "fast", "reduce_waypoints": false}),
    );
    assert_eq!(r.status, 200, "{}", r.text());
    let fc3 = r.json();
    conforms("/api/plan", "post", 200, "application/geo+json", &fc3);
    assert!(route_props(&fc3)["mission"].is_null());
    assert!(
        route_props(&fc3)["mission_error"]
            .as_str()
            .unwrap()
            .contains("preview")
    );
    let id3 = r.header("x-route-id").unwrap().to_string();
    for fmt in ["plan", "waypoints"] {
        let e = get(a, &format!("/api/routes/{id3}/{fmt}"));
        expect_error(
            &e,
            "/api/routes/{id}/{format}",
            "get",
            422,
            "no_mission",
            "reduce_waypoints",
        );
    }
    assert_eq!(get(a, &format!("/api/routes/{id3}/geojson")).status, 200);

    // A cap the route cannot meet: the route comes back, its mission is refused with the reason.
    let r = post_json(
        a,
        "/api/plan",
        &json!({"start": start, "goal": goal, "max_waypoints": 2, "waypoint_tolerance_m": 1.0}),
    );
    assert_eq!(r.status, 200, "{}", r.text());
    let fc4 = r.json();
    assert!(
        route_props(&fc4)["mission_error"]
            .as_str()
            .unwrap()
            .contains("cap"),
        "{}",
        route_props(&fc4)
    );
    let id4 = r.header("x-route-id").unwrap().to_string();
    let e = get(a, &format!("/api/routes/{id4}/plan"));
    expect_error(
        &e,
        "/api/routes/{id}/{format}",
        "get",
        422,
        "no_mission",
        "max-waypoints",
    );

    // Bad stops and mission options are 400s naming the field.
    let with = |extra: Value| {
        let mut b = json!({"start": start, "goal": goal});
        for (k, v) in extra.as_object().unwrap() {
            b[k] = v.clone();
        }
        b
    };
    let via_at = |o: Value| {
        let mut s = json!({"lat": via[0], "lon": via[1]});
        for (k, v) in o.as_object().unwrap() {
            s[k] = v.clone();
        }
        json!({ "via": [s] })
    };
    for (body, needle) in [
        (
            via_at(json!({"hold_s": 30.0, "hold_radius_m": 1.0})),
            "tighter",
        ),
        (via_at(json!({"hold_s": -1.0})), "via[0]"),
        (via_at(json!({"airspeed_mps": 1e6})), "via[0]"),
        (via_at(json!({"loiter": 3})), "via[0]"),
        (json!({"via": [[1.0]]}), "via[0]"),
        (json!({"via": ["x"]}), "via[0]"),
        (
            json!({"start": {"lat": 0.0, "lon": 0.0, "hold_s": 5.0}}),
            "start",
        ),
        (
            json!({"goal": {"lat": 0.0, "lon": 0.0, "airspeed_mps": 20.0}}),
            "goal",
        ),
        (json!({"goal": {"lat": 95.0, "lon": 0.0}}), "goal"),
        (json!({"mission_altitude": "agl"}), "mission_altitude"),
        (json!({"max_waypoints": 1}), "cap"),
        (json!({"waypoint_tolerance_m": 0.0}), "tolerance"),
        (json!({"waypoint_climb_allowance_m": -3.0}), "allowance"),
        (json!({"departure": "yesterday"}), "departure"),
        (
            json!({"start_heading_deg": 10.0, "start": {"lat": 0.0, "lon": 0.0, "heading_deg": 20.0}}),
            "differ",
        ),
    ] {
        let r = post_json(a, "/api/plan", &with(body.clone()));
        expect_error(&r, "/api/plan", "post", 400, "bad_request", needle);
    }
}
