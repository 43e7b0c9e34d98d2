//! Pictures: content, not just size. Every text of the SVG (parsed back, measured with the
//! embedded font) lies inside the picture and is drawn in the PNG where the SVG puts it; the
//! legend lists what is drawn; routes change the pixels along their path and not far from it;
//! the 3D camera finds the side that sees the route; small golden images match with a tolerance.
//!
//! Set `THALWEG_RENDER_SAMPLES=/some/dir` to also keep the pictures for a look, and
//! `THALWEG_UPDATE_GOLDEN=1` to rewrite the golden images in `tests/golden/`.

use std::path::PathBuf;

use thalweg::grid::Grid;
use thalweg::plan::{Route, RouteSample, SearchStats};
use thalweg::render::figure::{Element, Figure};
use thalweg::render::font::{self, FontWeight};
use thalweg::render::{
    Framing, Image, MapStyle, ProfileBand, ProfileStyle, Rgb, Scene, Theme, ThreatMark,
    View3dStyle, map_figure, profile_figure, view3d_figure,
};
use thalweg::terrain::Terrain;
use thalweg::valley::ValleyMap;

/// y (m) of the valley floor's centreline at x (m), for a terrain `size_m` across.
fn valley_y(x: f64, size_m: f64) -> f64 {
    size_m * (0.5 + 0.18 * (x / size_m * std::f64::consts::TAU).sin())
}

/// A ridge-and-valley landscape with one meandering valley running west to east.
fn landscape(n: usize, cell: f64) -> Terrain {
    let size = n as f64 * cell;
    Terrain::from_fn(n, n, cell, "synthetic valley", move |x, y| {
        let d = (y - valley_y(x, size)).abs() / size;
        let ridges = 120.0 * ((x / size * 9.0).sin() * (y / size * 7.0).cos());
        400.0 + 1600.0 * (d * 2.2).min(1.0).powf(0.8) + ridges * (d * 4.0).min(1.0)
    })
    .unwrap()
}

/// Valley cells: within one cell of the centreline.
fn valleys(t: &Terrain) -> ValleyMap {
    let size = t.extent().0;
    let mask = Grid::from_fn(t.width(), t.height(), |c, r| {
        let (x, y) = t.cell_center(c, r);
        (y - valley_y(x, size)).abs() <= t.cell_size()
    });
    let score = mask.map(|b| if *b { 1.0 } else { 0.0 });
    ValleyMap::from_mask(t, mask, score, "test")
}

/// A route through `pts` (workspace metres) at `agl` above the terrain, sampled every half cell.
fn route(t: &Terrain, name: &str, pts: &[(f64, f64)], agl: f64) -> Route {
    let step = t.cell_size() / 2.0;
    let mut samples: Vec<RouteSample> = Vec::new();
    let mut s = 0.0;
    let mut push = |x: f64, y: f64, s: f64, heading: f64| {
        let ground = t.elevation_at(x, y).unwrap();
        samples.push(RouteSample {
            x,
            y,
            z: ground + agl,
            heading,
            pitch: 0.0,
            terrain: ground,
            agl,
            s,
        });
    };
    for w in pts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len = (b.0 - a.0).hypot(b.1 - a.1);
        let n = (len / step).ceil().max(1.0) as usize;
        let heading = (b.0 - a.0).atan2(b.1 - a.1);
        for i in 0..n {
            let f = i as f64 / n as f64;
            push(
                a.0 + f * (b.0 - a.0),
                a.1 + f * (b.1 - a.1),
                s + f * len,
                heading,
            );
        }
        s += len;
    }
    let &(x, y) = pts.last().unwrap();
    push(x, y, s, 0.0);
    Route {
        planner: name.to_string(),
        waypoints: pts.iter().map(|p| [p.0, p.1, 0.0]).collect(),
        samples,
        stats: SearchStats::default(),
    }
}

/// Two routes: one along the valley floor, one over the ridges.
fn two_routes(t: &Terrain) -> (Route, Route, (f64, f64), (f64, f64)) {
    let size = t.extent().0;
    let (x0, x1) = (0.08 * size, 0.92 * size);
    let start = (x0, valley_y(x0, size));
    let goal = (x1, valley_y(x1, size));
    let valley: Vec<(f64, f64)> = (0..=40)
        .map(|i| {
            let x = x0 + (x1 - x0) * i as f64 / 40.0;
            (x, valley_y(x, size))
        })
        .collect();
    let a = route(t, "hybrid-astar", &valley, 60.0);
    let b = route(
        t,
        "dijkstra",
        &[start, (size * 0.5, size * 0.85), goal],
        120.0,
    );
    (a, b, start, goal)
}

fn keep(fig: &Figure, name: &str) {
    if let Some(dir) = std::env::var_os("THALWEG_RENDER_SAMPLES") {
        let dir = PathBuf::from(dir);
        std::fs::create_dir_all(&dir).unwrap();
        fig.save_png(&dir.join(format!("{name}.png"))).unwrap();
        fig.save_svg(&dir.join(format!("{name}.svg"))).unwrap();
    }
}

/// A `<text>` of the SVG with its measured box.
#[derive(Debug)]
struct SvgText {
    text: String,
    bbox: (f32, f32, f32, f32),
}

/// Parses the SVG back and measures every `<text>` with the embedded font.
fn svg_texts(svg: &str) -> (f32, f32, Vec<SvgText>) {
    use quick_xml::events::Event;
    let mut r = quick_xml::Reader::from_str(svg);
    let (mut w, mut h) = (0.0, 0.0);
    let mut out = Vec::new();
    let mut cur: Option<(f32, f32, f32, FontWeight, bool, String)> = None;
    let finish = |c: (f32, f32, f32, FontWeight, bool, String)| {
        let (x, y, size, weight, rotated, text) = c;
        let m = font::metrics(size, weight);
        let tw = font::text_width(&text, size, weight);
        let bbox = if rotated {
            (x - m.ascent, y - tw, x - m.descent, y)
        } else {
            (x, y - m.ascent, x + tw, y - m.descent)
        };
        SvgText { text, bbox }
    };
    loop {
        match r.read_event().unwrap() {
            Event::Start(e) if e.name().0 == "svg" || e.name().0 == "text" => {
                let attr = |k: &str| {
                    e.attributes().flatten().find(|a| a.key.0 == k).map(|a| {
                        a.normalized_value(quick_xml::XmlVersion::default())
                            .unwrap()
                            .into_owned()
                    })
                };
                let f = |k: &str| attr(k).unwrap().parse::<f32>().unwrap();
                if e.name().0 == "svg" {
                    (w, h) = (f("width"), f("height"));
                } else {
                    let weight = if attr("font-weight").as_deref() == Some("bold") {
                        FontWeight::Bold
                    } else {
                        FontWeight::Regular
                    };
                    cur = Some((
                        f("x"),
                        f("y"),
                        f("font-size"),
                        weight,
                        attr("transform").is_some(),
                        String::new(),
                    ));
                }
            }
            Event::Text(t) => {
                if let Some(c) = cur.as_mut() {
                    c.5.push_str(&t.xml10_content());
                }
            }
            Event::GeneralRef(g) => {
                if let Some(c) = cur.as_mut() {
                    c.5.push_str(match &*g {
                        "lt" => "<",
                        "gt" => ">",
                        "amp" => "&",
                        "quot" => "\"",
                        "apos" => "'",
                        other => panic!("unexpected entity {other}"),
                    });
                }
            }
            Event::End(e) if e.name().0 == "text" => {
                if let Some(c) = cur.take() {
                    out.push(finish(c));
                }
            }
            Event::Eof => break,
            _ => {}
        }
    }
    (w, h, out)
}

/// Checks every text of `fig`: inside the picture (from the SVG), and drawn in the PNG inside
/// its box (some pixels there differ from the picture under it). Returns the texts.
fn check_texts(fig: &Figure) -> Vec<String> {
    let svg = fig.to_svg();
    let (w, h, texts) = svg_texts(&svg);
    assert_eq!((w, h), (fig.width as f32, fig.height as f32));
    assert_eq!(
        texts.len(),
        fig.texts().len(),
        "every text element is SVG text"
    );
    let with = fig.to_image();
    let mut bare = fig.clone();
    strip_texts(&mut bare.elements);
    let without = bare.to_image();
    for t in &texts {
        let (x0, y0, x1, y1) = t.bbox;
        assert!(
            x0 >= -0.5 && y0 >= -0.5 && x1 <= w + 0.5 && y1 <= h + 0.5,
            "'{}' at {:?} leaves the {w} x {h} picture",
            t.text,
            t.bbox
        );
        if t.text.trim().is_empty() {
            continue;
        }
        let mut changed = 0;
        for y in y0.max(0.0) as usize..(y1.ceil() as usize).min(h as usize) {
            for x in x0.max(0.0) as usize..(x1.ceil() as usize).min(w as usize) {
                if diff(with.get(x, y).unwrap(), without.get(x, y).unwrap()) > 60 {
                    changed += 1;
                }
            }
        }
        assert!(
            changed >= 3,
            "'{}' is not drawn inside its SVG box {:?}",
            t.text,
            t.bbox
        );
    }
    texts.into_iter().map(|t| t.text).collect()
}

fn strip_texts(es: &mut Vec<Element>) {
    es.retain(|e| !matches!(e, Element::Text(_)));
    for e in es {
        if let Element::Clip { children, .. } = e {
            strip_texts(children);
        }
    }
}

fn diff(a: Rgb, b: Rgb) -> u32 {
    (0..3)
        .map(|k| (i32::from(a[k]) - i32::from(b[k])).unsigned_abs())
        .sum()
}

/// The map raster's placement in a map figure: (x0, y0, px_per_m).
fn raster_frame(fig: &Figure, scene: &Scene<'_>) -> (f64, f64, f64) {
    let win = scene.window();
    for e in &fig.elements {
        if let Element::Raster { x, y, image, .. } = e
            && image.width > 100
        {
            return (
                f64::from(*x),
                f64::from(*y),
                image.width as f64 / (win.2 - win.0),
            );
        }
    }
    panic!("no map raster");
}

#[test]
fn map_texts_fit_legend_lists_layers_and_routes_show() {
    let t = landscape(160, 30.0);
    let v = valleys(&t);
    let (a, b, start, goal) = two_routes(&t);
    let routes = [("hybrid-astar", &a), ("dijkstra", &b)];
    let mut scene = Scene::new(
        &t,
        &routes,
        start,
        goal,
        "Two routes over a synthetic valley",
    );
    scene.valleys = Some(&v);
    let fig = map_figure(&scene, &MapStyle::default()).unwrap();
    keep(&fig, "map");
    let texts = check_texts(&fig);
    for want in [
        "hybrid-astar",
        "dijkstra",
        "Start",
        "Goal",
        "Valley lines",
        "Elevation (m)",
        "N",
    ] {
        assert!(
            texts.iter().any(|t| t == want),
            "legend/furniture lacks '{want}': {texts:?}"
        );
    }
    assert!(
        texts.iter().any(|t| t.ends_with('E'))
            && texts.iter().any(|t| t.ends_with('N') && t.contains('°')),
        "graticule labels: {texts:?}"
    );
    assert!(
        texts
            .iter()
            .any(|t| t.ends_with(" km") || t.ends_with(" m")),
        "scale bar label"
    );

    // Route pixels: along the first route, the picture differs from the same map without
    // routes; 25 px to the side of the valley route (away from the other route) it does not.
    let none: [(&str, &Route); 0] = [];
    let mut bare_scene = scene.clone();
    bare_scene.routes = &none;
    bare_scene.framing = Framing::Route;
    let bare_style = MapStyle::default();
    // The window depends on the routes: frame both on the whole workspace to compare.
    scene.framing = Framing::Workspace;
    bare_scene.framing = Framing::Workspace;
    let with = map_figure(&scene, &MapStyle::default()).unwrap();
    let without = map_figure(&bare_scene, &bare_style).unwrap();
    let (x0, y0, s) = raster_frame(&with, &scene);
    let (img_a, img_b) = (with.to_image(), without.to_image());
    let (mut on, mut on_n, mut off, mut off_n) = (0u32, 0u32, 0u32, 0u32);
    let win = scene.window();
    for p in a.samples.iter().step_by(7).skip(6).take(40) {
        let (px, py) = (x0 + (p.x - win.0) * s, y0 + (win.3 - p.y) * s);
        on += diff(
            img_a.get(px as usize, py as usize).unwrap(),
            img_b.get(px as usize, py as usize).unwrap(),
        );
        on_n += 1;
        let qy = py + 25.0;
        off += diff(
            img_a.get(px as usize, qy as usize).unwrap(),
            img_b.get(px as usize, qy as usize).unwrap(),
        );
        off_n += 1;
    }
    let (on, off) = (on / on_n, off / off_n);
    assert!(
        on > 150 && off < 20,
        "route contrast {on}, off-route change {off}"
    );
}

#[test]
fn default_framing_zooms_on_a_short_route() {
    let t = landscape(400, 90.0); // 36 km
    let size = t.extent().0;
    let r = route(
        &t,
        "short",
        &[(0.4 * size, 0.5 * size), (0.42 * size, 0.55 * size)],
        80.0,
    );
    let routes = [("short", &r)];
    let scene = Scene::new(
        &t,
        &routes,
        (0.4 * size, 0.5 * size),
        (0.42 * size, 0.55 * size),
        "short",
    );
    let win = scene.window();
    assert!(
        win.2 - win.0 < 0.3 * size && win.3 - win.1 < 0.3 * size,
        "{win:?}"
    );
    assert!(win.0 <= 0.4 * size && win.2 >= 0.42 * size);
    let mut whole = scene.clone();
    whole.framing = Framing::Workspace;
    assert_eq!(whole.window(), (0.0, 0.0, size, size));
    // The route spans a good part of the map.
    let fig = map_figure(&scene, &MapStyle::default()).unwrap();
    let (_, _, s) = raster_frame(&fig, &scene);
    let len_px = r.samples.last().unwrap().s * s;
    assert!(len_px > 250.0, "{len_px}");
}

#[test]
fn overlays_are_drawn_and_listed() {
    let t = landscape(120, 30.0);
    let (a, _, start, goal) = two_routes(&t);
    let routes = [("hybrid-astar", &a)];
    let size = t.extent().0;
    let mut scene = Scene::new(&t, &routes, start, goal, "Overlays");
    scene.overlays.via_points = vec![(0.5 * size, valley_y(0.5 * size, size))];
    scene.overlays.no_fly_zones = vec![vec![
        (0.3 * size, 0.1 * size),
        (0.4 * size, 0.1 * size),
        (0.35 * size, 0.2 * size),
    ]];
    scene.overlays.threats = vec![ThreatMark {
        x: 0.7 * size,
        y: 0.3 * size,
        radius_m: Some(400.0),
        label: "SAM-1".into(),
    }];
    scene.overlays.profile_bands = vec![ProfileBand {
        label: "Exposed to threats".into(),
        color: [200, 20, 60],
        route: None,
        spans: vec![(500.0, 1200.0)],
    }];
    let fig = map_figure(&scene, &MapStyle::default()).unwrap();
    keep(&fig, "map_overlays");
    let texts = check_texts(&fig);
    for want in ["Via-point", "No-fly zone", "Threat", "SAM-1", "1"] {
        assert!(texts.iter().any(|t| t == want), "lacks '{want}': {texts:?}");
    }
    let sets = thalweg::render::figures(&scene).unwrap();
    let profile = &sets.iter().find(|(n, _)| *n == "profile").unwrap().1;
    assert!(
        check_texts(profile)
            .iter()
            .any(|t| t == "Exposed to threats")
    );
}

#[test]
fn profile_titles_fit_and_the_legend_explains_the_bands() {
    let t = landscape(160, 30.0);
    let (a, b, _, _) = two_routes(&t);
    let style = ProfileStyle {
        title: Some(
            "San Gabriel Mountains — Big Tujunga Canyon, SRTM 1″ resampled to 30 m, UTM zone 11N — hybrid-astar and dijkstra — elevation profile".into(),
        ),
        width_px: 900,
        safety_margin_m: 50.0,
        ..ProfileStyle::default()
    };
    let fig = profile_figure(&[("hybrid-astar", &a), ("dijkstra", &b)], &style).unwrap();
    keep(&fig, "profile");
    let texts = check_texts(&fig);
    for want in [
        "Terrain",
        "Clearance band (50 m)",
        "Min. safe altitude",
        "Distance along route (km)",
        "Altitude MSL (m)",
    ] {
        assert!(texts.iter().any(|t| t == want), "lacks '{want}': {texts:?}");
    }
    // The title is all there (wrapped), none of it cut.
    let joined = texts.join(" ");
    assert!(joined.contains("elevation profile") && joined.contains("San Gabriel"));
    assert!(texts.iter().any(|t| t.starts_with("hybrid-astar: ")));
}

#[test]
fn view3d_shows_routes_states_exaggeration_and_sees_past_the_ridge() {
    let t = landscape(160, 30.0);
    let v = valleys(&t);
    let (a, b, start, goal) = two_routes(&t);
    let routes = [("hybrid-astar", &a), ("dijkstra", &b)];
    let mut scene = Scene::new(&t, &routes, start, goal, "3D");
    scene.valleys = Some(&v);
    let fig = view3d_figure(&scene, &View3dStyle::default()).unwrap();
    keep(&fig, "view3d");
    let texts = check_texts(&fig);
    assert!(
        texts
            .iter()
            .any(|t| t.starts_with("Vertical exaggeration ×"))
    );
    for want in [
        "hybrid-astar",
        "dijkstra",
        "Ground shadow",
        "Hidden by terrain",
        "Start",
        "Goal",
    ] {
        assert!(texts.iter().any(|t| t == want), "lacks '{want}'");
    }
    // Hidden (dashed) length with the chosen camera is at most that of a low camera from the
    // north, where the ridge hides the valley route.
    let dashed = |f: &Figure| -> f32 {
        f.elements
            .iter()
            .filter_map(|e| match e {
                Element::Path {
                    points,
                    stroke: Some(s),
                    ..
                } if s.dash.is_some() => Some(
                    points
                        .windows(2)
                        .map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1))
                        .sum::<f32>(),
                ),
                _ => None,
            })
            .sum()
    };
    let low_north = View3dStyle {
        view_azimuth_deg: Some(0.0),
        view_elevation_deg: 12.0,
        auto_camera: false,
        ..View3dStyle::default()
    };
    let auto_low = View3dStyle {
        view_elevation_deg: 12.0,
        ..View3dStyle::default()
    };
    let f_north = view3d_figure(&scene, &low_north).unwrap();
    let f_auto = view3d_figure(&scene, &auto_low).unwrap();
    assert!(
        dashed(&f_auto) <= dashed(&f_north),
        "auto {} vs north {}",
        dashed(&f_auto),
        dashed(&f_north)
    );
    // Route pixels in the route colour exist.
    let c = Theme::default().route_color(0);
    let img = fig.to_image();
    let n = img.pixels().iter().filter(|p| diff(**p, c) < 30).count();
    assert!(n > 300, "{n}");
}

#[test]
fn bad_input_is_a_typed_error() {
    let t = landscape(40, 30.0);
    let (a, _, start, goal) = two_routes(&t);
    let routes = [("a", &a)];
    let scene = Scene::new(&t, &routes, (f64::NAN, 0.0), goal, "x");
    assert!(map_figure(&scene, &MapStyle::default()).is_err());
    assert!(view3d_figure(&scene, &View3dStyle::default()).is_err());
    let other = landscape(30, 30.0);
    let v = valleys(&other);
    let mut s2 = Scene::new(&t, &routes, start, goal, "x");
    s2.valleys = Some(&v);
    assert!(map_figure(&s2, &MapStyle::default()).is_err());
    let s3 = Scene::new(&t, &routes, start, goal, "x");
    let st = MapStyle {
        max_map_width_px: 10,
        ..MapStyle::default()
    };
    assert!(map_figure(&s3, &st).is_err());
    let v3 = View3dStyle {
        view_azimuth_deg: Some(f64::INFINITY),
        ..View3dStyle::default()
    };
    assert!(view3d_figure(&s3, &v3).is_err());
    let p = ProfileStyle {
        safety_margin_m: -1.0,
        ..ProfileStyle::default()
    };
    assert!(profile_figure(&routes, &p).is_err());
}

/// Compares `img` with `tests/golden/<name>.png`: at most 1 % of pixels may differ by more
/// than 48 (sum over channels) and the mean difference must stay under 3.
fn golden(img: &Image, name: &str) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/golden")
        .join(format!("{name}.png"));
    if std::env::var("THALWEG_UPDATE_GOLDEN").is_ok_and(|v| v == "1") {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        img.save_png(&path).unwrap();
        return;
    }
    let dec = png::Decoder::new(std::io::BufReader::new(
        std::fs::File::open(&path).unwrap_or_else(|e| {
            panic!(
                "{}: {e} (THALWEG_UPDATE_GOLDEN=1 writes it)",
                path.display()
            )
        }),
    ));
    let mut r = dec.read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size().unwrap()];
    let info = r.next_frame(&mut buf).unwrap();
    assert_eq!(
        (info.width as usize, info.height as usize),
        (img.width(), img.height()),
        "{name}: size"
    );
    let (mut big, mut total) = (0usize, 0u64);
    for (i, p) in img.pixels().iter().enumerate() {
        let g = [buf[3 * i], buf[3 * i + 1], buf[3 * i + 2]];
        let d = diff(*p, g);
        total += u64::from(d);
        if d > 48 {
            big += 1;
        }
    }
    let n = img.pixels().len();
    let mean = total as f64 / n as f64;
    assert!(
        big * 100 <= n && mean < 3.0,
        "{name}: {big} of {n} pixels differ, mean {mean:.2}"
    );
}

#[test]
fn small_pictures_match_their_goldens() {
    let t = landscape(48, 50.0);
    let v = valleys(&t);
    let (a, b, start, goal) = two_routes(&t);
    let routes = [("hybrid-astar", &a), ("dijkstra", &b)];
    let mut scene = Scene::new(&t, &routes, start, goal, "Golden");
    scene.valleys = Some(&v);
    let theme = Theme::default();
    let map = map_figure(
        &scene,
        &MapStyle {
            theme: theme.clone(),
            max_map_width_px: 240,
            max_map_height_px: 240,
            ..MapStyle::default()
        },
    )
    .unwrap();
    golden(&map.to_image(), "map");
    let v3 = view3d_figure(
        &scene,
        &View3dStyle {
            width_px: 480,
            height_px: 320,
            max_quads: 48,
            ..View3dStyle::default()
        },
    )
    .unwrap();
    golden(&v3.to_image(), "view3d");
    let pr = profile_figure(
        &routes,
        &ProfileStyle {
            width_px: 480,
            panel_height_px: 100,
            ..ProfileStyle::default()
        },
    )
    .unwrap();
    golden(&pr.to_image(), "profile");
}

#[test]
fn real_tile_pictures_show_the_route() {
    let Some(path) = crate::it::common::dem("S33W070.hgt") else {
        return;
    };
    let dem = thalweg::dem::open(&path).unwrap();
    let t = Terrain::from_grid(
        dem.elevation.clone(),
        90.0,
        500_000.0,
        6_300_000.0,
        thalweg::grid::Crs::utm(19, false).unwrap(),
        "Andes S33W070",
    )
    .unwrap();
    let (w, h) = t.extent();
    let pts = [
        (0.35 * w, 0.4 * h),
        (0.42 * w, 0.45 * h),
        (0.5 * w, 0.43 * h),
    ];
    let r = route(&t, "straight", &pts, 150.0);
    let routes = [("straight", &r)];
    let scene = Scene::new(&t, &routes, pts[0], pts[2], "Andes S33W070 — straight");
    for (name, fig) in thalweg::render::figures(&scene).unwrap() {
        keep(&fig, &format!("real_{name}"));
        let texts = check_texts(&fig);
        assert!(texts.iter().any(|t| t == "straight"), "{name}");
        let img = fig.to_image();
        let c = Theme::default().route_color(0);
        let n = img.pixels().iter().filter(|p| diff(**p, c) < 30).count();
        assert!(n > 300, "{name}: {n} route pixels");
    }
}

#[test]
fn compare_writes_the_figure_set_per_pair() {
    if crate::it::common::data_dir().is_none() {
        return;
    }
    let scenario = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios/ws1-sangabriel.toml");
    let dir = tempfile::tempdir().unwrap();
    let out = crate::it::common::thalweg()
        .args(["--quiet", "compare"])
        .arg(&scenario)
        .args([
            "--planners",
            "dijkstra,dijkstra-valley",
            "--repeat",
            "1",
            "--out",
        ])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for pair in ["upper-canyon", "lower-canyon"] {
        for kind in ["map", "3d", "profile"] {
            let png = dir.path().join(format!("figures/{pair}-{kind}.png"));
            assert!(
                std::fs::metadata(&png).unwrap().len() > 10_000,
                "{}",
                png.display()
            );
            let svg =
                std::fs::read_to_string(dir.path().join(format!("figures/{pair}-{kind}.svg")))
                    .unwrap();
            let (_, _, texts) = svg_texts(&svg);
            for want in ["dijkstra", "dijkstra-valley"] {
                assert!(
                    texts.iter().any(|t| t.text == want),
                    "{pair}-{kind} lacks '{want}'"
                );
            }
        }
    }
    let bad = crate::it::common::thalweg()
        .args(["--quiet", "compare"])
        .arg(&scenario)
        .args(["--pictures", "jpeg"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("jpeg"));
}

#[test]
fn plan_writes_png_and_svg_pictures() {
    let Some(dem) = crate::it::common::dem("sangabriel_bigtujunga_srtm30m_utm11.tif") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let (png, svg) = (dir.path().join("r"), dir.path().join("v"));
    let out = crate::it::common::thalweg()
        .args(["--quiet", "plan"])
        .arg(&dem)
        .args([
            "--from",
            "34.30642,-118.16110",
            "--to",
            "34.30745,-118.10863",
        ])
        .arg("-o")
        .arg(dir.path().join("r.geojson"))
        .arg("--png")
        .arg(&png)
        .arg("--svg")
        .arg(&svg)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for kind in ["map", "3d", "profile"] {
        let p = dir.path().join(format!("r-{kind}.png"));
        let img = image_png_size(&p);
        assert!(img.0 >= 400 && img.1 >= 300, "{kind}: {img:?}");
        let text = std::fs::read_to_string(dir.path().join(format!("v-{kind}.svg"))).unwrap();
        let (w, h, texts) = svg_texts(&text);
        assert!(w >= 400.0 && h >= 300.0, "{kind}: {w}×{h}");
        assert!(
            texts.iter().any(|t| t.text == "hybrid-astar"),
            "v-{kind}.svg has no legend entry for the planner: {:?}",
            texts.iter().map(|t| &t.text).collect::<Vec<_>>()
        );
        for t in &texts {
            let (x0, y0, x1, y1) = t.bbox;
            assert!(
                x0 >= -0.5 && y0 >= -0.5 && x1 <= w + 0.5 && y1 <= h + 0.5,
                "v-{kind}.svg: '{}' at {:?} leaves the {w}×{h} picture",
                t.text,
                t.bbox
            );
        }
    }
    // No half-written pictures are left next to them.
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names.len(), 7, "{names:?}");
}

/// Width and height from a PNG's IHDR chunk.
fn image_png_size(path: &std::path::Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap();
    assert_eq!(
        &b[..8],
        b"\x89PNG\r\n\x1a\n",
        "{} is not a PNG",
        path.display()
    );
    let be = |o: usize| u32::from_be_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
    (be(16), be(20))
}
