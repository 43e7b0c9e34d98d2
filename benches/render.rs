//! Picture rendering on a full-tile-sized (1201 x 1201, 90 m) synthetic terrain with two
//! routes: building each figure (map, 3D view, profile), drawing it as PNG (tiny-skia) and
//! writing it as SVG, and the whole set of a pair (all three, both backends).

use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use thalweg::plan::{Route, RouteSample, SearchStats};
use thalweg::render::{
    MapStyle, ProfileStyle, Scene, View3dStyle, figures, map_figure, profile_figure, view3d_figure,
};
use thalweg::terrain::Terrain;

fn straight(t: &Terrain, a: (f64, f64), b: (f64, f64), agl: f64) -> Route {
    let len = (b.0 - a.0).hypot(b.1 - a.1);
    let n = (len / (t.cell_size() / 2.0)).ceil() as usize;
    let samples = (0..=n)
        .map(|i| {
            let f = i as f64 / n as f64;
            let (x, y) = (a.0 + f * (b.0 - a.0), a.1 + f * (b.1 - a.1));
            let g = t.elevation_at(x, y).unwrap();
            RouteSample {
                x,
                y,
                z: g + agl,
                heading: (b.0 - a.0).atan2(b.1 - a.1),
                pitch: 0.0,
                terrain: g,
                agl,
                s: f * len,
            }
        })
        .collect();
    Route {
        planner: "straight".into(),
        samples,
        waypoints: vec![],
        stats: SearchStats::default(),
    }
}

fn benches(c: &mut Criterion) {
    let t = Terrain::from_fn(1201, 1201, 90.0, "bench", |x, y| {
        1500.0 + 600.0 * (x / 7000.0).sin() * (y / 5000.0).cos() + 0.01 * x
    })
    .unwrap();
    let (w, h) = t.extent();
    let (s, g) = ((0.1 * w, 0.2 * h), (0.9 * w, 0.8 * h));
    let a = straight(&t, s, g, 100.0);
    let b = straight(&t, s, (0.5 * w, 0.9 * h), 150.0);
    let routes = [("a", &a), ("b", &b)];
    let scene = Scene::new(&t, &routes, s, g, "bench");
    let mut group = c.benchmark_group("render_1201");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(6));
    group.bench_function("map_png", |bch| {
        bch.iter(|| map_figure(&scene, &MapStyle::default()).unwrap().to_image())
    });
    group.bench_function("view3d_png", |bch| {
        bch.iter(|| {
            view3d_figure(&scene, &View3dStyle::default())
                .unwrap()
                .to_image()
        })
    });
    group.bench_function("profile_png", |bch| {
        bch.iter(|| {
            profile_figure(&routes, &ProfileStyle::default())
                .unwrap()
                .to_image()
        })
    });
    group.bench_function("map_svg", |bch| {
        bch.iter(|| map_figure(&scene, &MapStyle::default()).unwrap().to_svg())
    });
    group.bench_function("pair_set_png_svg", |bch| {
        bch.iter(|| {
            for (_, f) in figures(&scene).unwrap() {
                let _ = f.to_image().encode_png().unwrap();
                let _ = f.to_svg();
            }
        })
    });
    group.finish();
}

criterion_group!(group, benches);
criterion_main!(group);
