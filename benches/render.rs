//! Picture rendering on a full-tile-sized (1201 x 1201, 90 m) synthetic terrain: the 2D map,
//! the 3D view and the profile, each with two routes.

use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use thalweg::plan::{Route, RouteSample, SearchStats};
use thalweg::render::{
    MapStyle, ProfileStyle, View3dStyle, render_map, render_profile, render_view3d,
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
    let mut group = c.benchmark_group("render_1201");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(4));
    group.bench_function("map2d", |bch| {
        bch.iter(|| render_map(&t, None, &routes, s, g, &MapStyle::default()).unwrap())
    });
    group.bench_function("view3d", |bch| {
        bch.iter(|| render_view3d(&t, None, &routes, s, g, &View3dStyle::default()).unwrap())
    });
    group.bench_function("profile", |bch| {
        bch.iter(|| render_profile(&routes, &ProfileStyle::default()).unwrap())
    });
    group.finish();
}

criterion_group!(group, benches);
criterion_main!(group);
