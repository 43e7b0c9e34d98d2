//! Pictures: the map, the 3D view and the profile come out at the expected size, are not blank,
//! and show the routes, the legend text and the markers where they belong.
//!
//! Set `THALWEG_RENDER_SAMPLES=/some/dir` to also keep the PNGs for a look.

use std::collections::HashSet;

use thalweg::grid::Grid;
use thalweg::plan::{Route, RouteSample, SearchStats};
use thalweg::render::{
    Image, MapStyle, ProfileStyle, RenderError, Rgb, Theme, View3dStyle, map_frame, render_map,
    render_profile, render_view3d,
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
    for w in pts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len = (b.0 - a.0).hypot(b.1 - a.1);
        let n = (len / step).ceil().max(1.0) as usize;
        let heading = (b.0 - a.0).atan2(b.1 - a.1);
        for i in 0..n {
            let f = i as f64 / n as f64;
            let (x, y) = (a.0 + f * (b.0 - a.0), a.1 + f * (b.1 - a.1));
            let ground = t.elevation_at(x, y).unwrap();
            samples.push(RouteSample {
                x,
                y,
                z: ground + agl,
                heading,
                pitch: 0.0,
                terrain: ground,
                agl,
                s: s + f * len,
            });
        }
        s += len;
    }
    let &(x, y) = pts.last().unwrap();
    let ground = t.elevation_at(x, y).unwrap();
    let heading = samples.last().map_or(0.0, |p| p.heading);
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
    Route {
        planner: name.to_string(),
        waypoints: pts.iter().map(|p| [p.0, p.1, 0.0]).collect(),
        samples,
        stats: SearchStats::default(),
    }
}

/// Two routes: one along the valley floor, one straight over the ridges.
fn two_routes(t: &Terrain) -> (Route, Route, (f64, f64), (f64, f64)) {
    let size = t.extent().0;
    let x0 = 0.08 * size;
    let x1 = 0.92 * size;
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

fn distinct_colours(img: &Image) -> usize {
    img.pixels().iter().copied().collect::<HashSet<Rgb>>().len()
}

fn count(img: &Image, c: Rgb) -> usize {
    img.pixels().iter().filter(|p| **p == c).count()
}

/// Dark (text-like) pixels inside a box.
fn dark_in(img: &Image, x0: usize, y0: usize, x1: usize, y1: usize) -> usize {
    let mut n = 0;
    for y in y0..y1.min(img.height()) {
        for x in x0..x1.min(img.width()) {
            let p = img.get(x, y).unwrap();
            if p.iter().all(|&v| v < 90) {
                n += 1;
            }
        }
    }
    n
}

fn keep(img: &Image, name: &str) {
    if let Some(dir) = std::env::var_os("THALWEG_RENDER_SAMPLES") {
        let dir = std::path::PathBuf::from(dir);
        std::fs::create_dir_all(&dir).unwrap();
        img.save_png(dir.join(name)).unwrap();
    }
}

#[test]
fn map_shows_relief_routes_valleys_markers_and_legend() {
    let t = landscape(160, 30.0);
    let v = valleys(&t);
    let (a, b, start, goal) = two_routes(&t);
    let style = MapStyle::default();
    let img = render_map(
        &t,
        Some(&v),
        &[("hybrid-astar", &a), ("dijkstra", &b)],
        start,
        goal,
        &style,
    )
    .unwrap();
    keep(&img, "map.png");
    let frame = map_frame(&t, &style);
    // Size: the map raster fits the limit and the picture adds the side panel and margins.
    assert_eq!(frame.width_px, 900);
    assert_eq!(frame.height_px, 900);
    assert!(
        img.width() > 900 + 150 && img.width() <= 1300,
        "{}",
        img.width()
    );
    assert!(
        img.height() > 900 && img.height() <= 1050,
        "{}",
        img.height()
    );
    assert!(distinct_colours(&img) > 2000, "{}", distinct_colours(&img));
    let theme = Theme::default();
    // Route pixels sit at the projected route positions (the first route is drawn on top).
    let mut hits = 0;
    let mut checked = 0;
    for p in a.samples.iter().step_by(10).skip(2) {
        let (px, py) = frame.to_px(p.x, p.y);
        checked += 1;
        if img.get(px as usize, py as usize) == Some(theme.route_color(0)) {
            hits += 1;
        }
    }
    assert!(
        hits * 10 >= checked * 8,
        "{hits}/{checked} route samples coloured"
    );
    assert!(count(&img, theme.route_color(1)) > 500);
    // Valley points, start and goal markers.
    let red = img
        .pixels()
        .iter()
        .filter(|p| p[0] > 180 && p[1] < 70 && p[2] < 70)
        .count();
    assert!(red > 300, "{red} valley pixels");
    assert!(count(&img, theme.start) > 40);
    assert!(count(&img, theme.goal) > 40);
    // Title and legend text.
    assert!(dark_in(&img, 0, 0, img.width(), frame.y0 as usize) > 300);
    let panel_x = (frame.x0 + frame.width_px as f64) as usize + 10;
    assert!(dark_in(&img, panel_x, frame.y0 as usize, img.width(), img.height()) > 500);
    // Outside the map and panel the page stays white.
    assert_eq!(img.get(2, img.height() - 2), Some(theme.background));
    // The PNG round-trips with the expected size.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("map.png");
    img.save_png(&path).unwrap();
    let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&path).unwrap()));
    let r = dec.read_info().unwrap();
    assert_eq!(
        (r.info().width as usize, r.info().height as usize),
        (img.width(), img.height())
    );
}

#[test]
fn map_of_a_small_terrain_is_scaled_up_and_small_routes_still_show() {
    let t = landscape(40, 50.0);
    let (a, _, start, goal) = two_routes(&t);
    let style = MapStyle {
        max_map_width_px: 600,
        max_map_height_px: 400,
        ..MapStyle::default()
    };
    let img = render_map(&t, None, &[("only", &a)], start, goal, &style).unwrap();
    let frame = map_frame(&t, &style);
    assert_eq!((frame.width_px, frame.height_px), (400, 400));
    assert!((frame.px_per_cell - 10.0).abs() < 1e-9);
    let (px, py) = frame.to_px(a.samples[20].x, a.samples[20].y);
    assert_eq!(
        img.get(px as usize, py as usize),
        Some(Theme::default().route_color(0))
    );
}

#[test]
fn view3d_has_the_requested_size_terrain_routes_and_legend() {
    let t = landscape(160, 30.0);
    let v = valleys(&t);
    let (a, b, start, goal) = two_routes(&t);
    let style = View3dStyle::default();
    let img = render_view3d(
        &t,
        Some(&v),
        &[("hybrid-astar", &a), ("dijkstra", &b)],
        start,
        goal,
        &style,
    )
    .unwrap();
    keep(&img, "view3d.png");
    assert_eq!((img.width(), img.height()), (1200, 800));
    assert!(distinct_colours(&img) > 2000, "{}", distinct_colours(&img));
    let theme = Theme::default();
    assert!(count(&img, theme.route_color(0)) > 300);
    assert!(count(&img, theme.route_color(1)) > 200);
    assert!(count(&img, theme.goal) > 20);
    // Title and legend text.
    assert!(dark_in(&img, 0, 0, 1200, 70) > 300);
    assert!(dark_in(&img, 900, 70, 1200, 800) > 400);
    // Terrain occupies the viewport centre; the top-left sky is not terrain.
    let c = img.get(450, 450).unwrap();
    assert_ne!(c, theme.background);
}

#[test]
fn view3d_hides_a_route_behind_a_ridge() {
    // A high wall across the middle, a route at low altitude behind it as seen from the south.
    let t = Terrain::from_fn(100, 100, 30.0, "wall", |_, y| {
        if (1200.0..1500.0).contains(&y) {
            900.0
        } else {
            100.0
        }
    })
    .unwrap();
    let behind = route(&t, "behind", &[(600.0, 2400.0), (2400.0, 2400.0)], 20.0);
    let style = View3dStyle {
        view_azimuth_deg: 180.0,
        view_elevation_deg: 10.0,
        vertical_exaggeration: Some(1.0),
        drop_lines: 0,
        ..View3dStyle::default()
    };
    let seen = render_view3d(
        &t,
        None,
        &[("behind", &behind)],
        (600.0, 2400.0),
        (2400.0, 2400.0),
        &style,
    )
    .unwrap();
    let open_style = View3dStyle {
        view_elevation_deg: 60.0,
        ..style.clone()
    };
    let open = render_view3d(
        &t,
        None,
        &[("behind", &behind)],
        (600.0, 2400.0),
        (2400.0, 2400.0),
        &open_style,
    )
    .unwrap();
    let blue = Theme::default().route_color(0);
    assert!(
        count(&open, blue) > 5 * count(&seen, blue).max(1),
        "{} vs {}",
        count(&open, blue),
        count(&seen, blue)
    );
}

#[test]
fn profile_stacks_one_panel_per_route_with_axes_and_legend() {
    let t = landscape(160, 30.0);
    let (a, b, _, _) = two_routes(&t);
    let style = ProfileStyle {
        elevation_range: Some(t.elevation_range()),
        ..ProfileStyle::default()
    };
    let one = render_profile(&[("hybrid-astar", &a)], &style).unwrap();
    let img = render_profile(&[("hybrid-astar", &a), ("dijkstra", &b)], &style).unwrap();
    keep(&img, "profile.png");
    assert_eq!(img.width(), 1200);
    assert_eq!(one.width(), 1200);
    assert!(img.height() > one.height() + style.panel_height_px);
    assert!(distinct_colours(&img) > 500, "{}", distinct_colours(&img));
    let theme = Theme::default();
    assert!(count(&img, theme.route_color(0)) > 500);
    assert!(count(&img, theme.route_color(1)) > 500);
    // Clearance band: orange-tinted pixels.
    let band = img
        .pixels()
        .iter()
        .filter(|p| p[0] > 200 && p[1] > 100 && p[1] < 200 && p[2] < 140)
        .count();
    assert!(band > 1000, "{band}");
    // Legend text on the right, tick labels on the left.
    assert!(dark_in(&img, 950, 60, 1200, 300) > 300);
    assert!(dark_in(&img, 0, 60, 100, img.height()) > 100);
}

#[test]
fn bad_input_is_a_typed_error() {
    let t = landscape(40, 30.0);
    let other = landscape(30, 30.0);
    let (a, _, s, g) = two_routes(&t);
    let err = render_map(&t, Some(&valleys(&other)), &[], s, g, &MapStyle::default());
    assert!(matches!(err, Err(RenderError::InvalidParameter(_))));
    let bad = MapStyle {
        max_map_width_px: 0,
        ..MapStyle::default()
    };
    assert!(render_map(&t, None, &[], s, g, &bad).is_err());
    let bad3 = View3dStyle {
        vertical_exaggeration: Some(-1.0),
        ..View3dStyle::default()
    };
    assert!(render_view3d(&t, None, &[("a", &a)], s, g, &bad3).is_err());
    let nan = render_view3d(&t, None, &[], (f64::NAN, 0.0), g, &View3dStyle::default());
    assert!(matches!(nan, Err(RenderError::InvalidParameter(_))));
    let bad_p = ProfileStyle {
        safety_margin_m: f64::NAN,
        ..ProfileStyle::default()
    };
    assert!(render_profile(&[("a", &a)], &bad_p).is_err());
}

#[test]
fn full_tile_sized_terrain_renders_with_bounded_work() {
    // A 1201 x 1201 tile at 90 m: the map resamples to 900 px and the 3D view subsamples to
    // ~300 quads per side, so each picture touches about a million pixels.
    let t = landscape(1201, 90.0);
    let (a, b, start, goal) = two_routes(&t);
    let routes = [("hybrid-astar", &a), ("dijkstra", &b)];
    let map = render_map(&t, None, &routes, start, goal, &MapStyle::default()).unwrap();
    assert_eq!(map_frame(&t, &MapStyle::default()).width_px, 900);
    assert!(map.width() <= 1300);
    let v3 = render_view3d(&t, None, &routes, start, goal, &View3dStyle::default()).unwrap();
    assert_eq!((v3.width(), v3.height()), (1200, 800));
    keep(&v3, "view3d_tile.png");
    let pr = render_profile(&routes, &ProfileStyle::default()).unwrap();
    assert_eq!(pr.width(), 1200);
}

#[test]
fn real_tile_pictures_are_not_blank() {
    // The Andes SRTM3 tile (1201 x 1201, geographic). For pictures only, its grid is wrapped as a
    // metric workspace of ~90 m cells (close to the real 92 m x 78 m spacing at 33°S).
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
        (0.15 * w, 0.3 * h),
        (0.45 * w, 0.55 * h),
        (0.85 * w, 0.7 * h),
    ];
    let r = route(&t, "straight", &pts, 150.0);
    let routes = [("straight", &r)];
    let map = render_map(&t, None, &routes, pts[0], pts[2], &MapStyle::default()).unwrap();
    keep(&map, "real_map.png");
    assert!(distinct_colours(&map) > 5000);
    let v3 = render_view3d(&t, None, &routes, pts[0], pts[2], &View3dStyle::default()).unwrap();
    keep(&v3, "real_view3d.png");
    assert!(distinct_colours(&v3) > 5000);
    assert!(count(&v3, Theme::default().route_color(0)) > 200);
    let pstyle = ProfileStyle {
        elevation_range: Some(t.elevation_range()),
        ..ProfileStyle::default()
    };
    let pr = render_profile(&routes, &pstyle).unwrap();
    keep(&pr, "real_profile.png");
    assert!(count(&pr, Theme::default().route_color(0)) > 500);
}
