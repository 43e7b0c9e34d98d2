//! `thalweg demo`: the whole pipeline on the embedded synthetic terrain, no data directory.

use crate::it::common::thalweg;

#[test]
fn demo_writes_the_whole_pipeline_and_hybrid_astar_is_flyable() {
    let dir = tempfile::tempdir().unwrap();
    let out = thalweg()
        .args(["--quiet", "demo", "--out"])
        .arg(dir.path())
        .env("THALWEG_DATA", "/nonexistent")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("| hybrid-astar |"), "{stdout}");
    for f in [
        "table.md",
        "table.csv",
        "table.json",
        "demo-map.png",
        "demo-3d.png",
        "demo-profile.png",
        "routes/hybrid-astar.geojson",
        "routes/hybrid-astar.kml",
        "routes/hybrid-astar.gpx",
        "routes/hybrid-astar.csv",
        "routes/hybrid-astar.plan",
        "valleys.tif",
        "terrain.tif",
        "summary.json",
        "terrain.png",
    ] {
        let p = dir.path().join(f);
        assert!(
            p.is_file() && std::fs::metadata(&p).unwrap().len() > 100,
            "{f} missing or empty"
        );
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["size"][0], 256);
    let relief =
        summary["elevation_m"][1].as_f64().unwrap() - summary["elevation_m"][0].as_f64().unwrap();
    assert!((relief - 1500.0).abs() < 0.1, "{relief}");
    let png = std::fs::File::open(dir.path().join("terrain.png")).unwrap();
    let info = png::Decoder::new(std::io::BufReader::new(png))
        .read_info()
        .unwrap();
    assert_eq!((info.info().width, info.info().height), (256, 256));
    let rows = summary["table"]["rows"].as_array().unwrap();
    let ha = rows.iter().find(|r| r["method"] == "hybrid-astar").unwrap();
    assert_eq!(ha["flyable"], true, "{ha}");
    // Hybrid A* follows the valleys much better than the shortest surface path.
    let dj = rows.iter().find(|r| r["method"] == "dijkstra").unwrap();
    assert!(
        ha["valley_deviation_m"].as_f64().unwrap()
            < 0.7 * dj["valley_deviation_m"].as_f64().unwrap(),
        "{ha} vs {dj}"
    );
    assert_eq!(rows.len(), thalweg::plan::registry::PLANNERS.len());
}
