//! Robustness: the regression inputs of issue 10 and the fuzz corpus replayed through the
//! readers and the whole pipeline (never a panic), implausible elevations, bounded
//! allocations, files that are not regular files, and DEM values of every kind (property test).

use std::path::{Path, PathBuf};

use proptest::prelude::*;
use thalweg::fuzzing::{self, Outcome};
use thalweg::grid::{Crs, Grid};
use thalweg::terrain::Terrain;

use super::common::thalweg;

fn fuzz_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz")
}

fn regression(name: &str) -> PathBuf {
    fuzz_dir().join("regressions").join(name)
}

/// Every file under `fuzz/regressions` and `fuzz/corpus/*`.
fn replay_files() -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut dirs = vec![fuzz_dir().join("regressions")];
    if let Ok(rd) = std::fs::read_dir(fuzz_dir().join("corpus")) {
        dirs.extend(rd.flatten().map(|e| e.path()).filter(|p| p.is_dir()));
    }
    for d in dirs {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_file() && p.extension().is_none_or(|x| x != "md") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

#[test]
fn regression_corpus_replays_without_panics() {
    let files = replay_files();
    assert!(files.len() >= 9, "regression corpus missing: {files:?}");
    for f in &files {
        let bytes = std::fs::read(f).unwrap();
        let name = f.file_name().unwrap().to_string_lossy().into_owned();
        // Every reader on every file (what the reader targets do), then the pipeline.
        for format in [
            thalweg::dem::DemFormat::GeoTiff,
            thalweg::dem::DemFormat::Hgt,
            thalweg::dem::DemFormat::EsriAscii,
            thalweg::dem::DemFormat::Npz,
        ] {
            let _ = fuzzing::read_dem(format, &name, &bytes);
        }
        let _ = fuzzing::pipeline(&name, &bytes);
    }
}

#[test]
fn undeclared_nodata_plans_or_says_no_route() {
    for name in [
        "undeclared_nodata.asc",
        "big_positive.asc",
        "uint32_max.tif",
        "float_neg_max.tif",
    ] {
        let bytes = std::fs::read(regression(name)).unwrap();
        let dem = fuzzing::read_any(name, &bytes).unwrap();
        let o = fuzzing::pipeline_dem(&dem);
        assert_ne!(o, Outcome::Refused, "{name}");
    }
    let bytes = std::fs::read(regression("all_implausible.asc")).unwrap();
    assert_eq!(
        fuzzing::pipeline("all_implausible.asc", &bytes),
        Outcome::Refused
    );
}

#[test]
fn implausible_cells_are_counted_by_info_and_plan() {
    let out = thalweg()
        .args(["info", "--json"])
        .arg(regression("undeclared_nodata.asc"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(j["implausible_cells"], 4);
    assert_eq!(j["max_m"], 1376.0);
    // Nothing plausible: exit 2 with the reason.
    let out = thalweg()
        .arg("info")
        .arg(regression("all_implausible.asc"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no plausible elevation"));
}

#[test]
fn impossible_georeferences_and_shared_tiles_are_refused() {
    for (name, extra, want) in [
        ("lat_1e20.asc", Some("EPSG:4326"), "beyond the poles"),
        ("zero_cell.asc", None, "cell size"),
        ("same_tile_offsets.tif", None, "hold only 512 bytes"),
        // Found by the pipeline fuzzer: cells 4.4e-258° wide and 0.0078° tall.
        ("degenerate_cells.tif", None, "cells of"),
    ] {
        let mut cmd = thalweg();
        cmd.arg("info").arg(regression(name));
        if let Some(c) = extra {
            cmd.args(["--crs", c]);
        }
        let out = cmd.output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(want), "{name}: {err}");
    }
}

#[test]
fn tag_value_counts_cannot_ask_for_gigabytes() {
    // Found by the read_geotiff fuzzer: a 2.4 KB TIFF whose georeference tag declares 2^26
    // DOUBLE values; the tiff crate sized the value vector (2 GiB) before reading them. Tag
    // vectors are now bounded by the file's own length.
    let mut cmd = thalweg();
    cmd.arg("info").arg(regression("tag_count_bomb.tif"));
    let (code, err, peak) = super::budget::run_with_peak(&mut cmd);
    assert!(matches!(code, 0..=2), "exit {code}: {err}");
    assert!(
        peak < 256 << 20,
        "info used {} MiB on a {} byte file: {err}",
        peak >> 20,
        std::fs::metadata(regression("tag_count_bomb.tif"))
            .unwrap()
            .len()
    );
}

#[test]
fn info_refuses_what_is_not_a_regular_file() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("pipe");
    let made = std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .is_ok_and(|s| s.success());
    // A folder is a source (the mosaic of its DEMs): an empty one says it holds none.
    let mut paths = vec![(dir.path().to_path_buf(), "holding no DEM")];
    if Path::new("/dev/zero").exists() {
        paths.push(("/dev/zero".into(), "regular file"));
    }
    if made {
        paths.push((fifo, "regular file"));
    }
    for (p, needle) in paths {
        let out = thalweg().arg("info").arg(&p).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{}: {err}", p.display());
        assert!(err.contains(needle), "{}: {err}", p.display());
    }
}

#[test]
fn detector_parameters_that_would_explode_are_refused() {
    let dem = regression("undeclared_nodata.asc");
    for (flags, want) in [
        (vec!["--method", "obstruction", "--step-m", "1e-6"], "step"),
        (vec!["--sigma-m", "1e6"], "sigma"),
    ] {
        let dir = tempfile::tempdir().unwrap();
        let out = thalweg()
            .arg("valleys")
            .arg(&dem)
            .args(&flags)
            .arg("-o")
            .arg(dir.path().join("v.geojson"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{flags:?}: {err}");
        assert!(err.contains(want), "{flags:?}: {err}");
        assert!(!dir.path().join("v.geojson").exists());
    }
}

#[test]
fn tiny_climb_limit_is_bounded() {
    // max_climb_deg = 0.001 once made the altitude guide allocate gigabytes; now the guide is
    // left out and the planner ends within its budget (or with a clean outcome).
    let dir = tempfile::tempdir().unwrap();
    let ac = dir.path().join("ac.toml");
    std::fs::write(&ac, "max_climb_deg = 0.001\n").unwrap();
    let out = thalweg()
        .arg("plan")
        .arg(regression("undeclared_nodata.asc"))
        .args([
            "--from",
            "46.005,8.005",
            "--to",
            "46.035,8.035",
            "--max-time",
            "20",
        ])
        .arg("--aircraft")
        .arg(&ac)
        .arg("-o")
        .arg(dir.path().join("r.geojson"))
        .output()
        .unwrap();
    let code = out.status.code();
    assert!(
        matches!(code, Some(0..=2)),
        "{code:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Elevations of every awkward kind.
fn any_value() -> impl Strategy<Value = f32> {
    prop_oneof![
        4 => -100.0f32..3000.0,
        1 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
        1 => Just(f32::NEG_INFINITY),
        1 => Just(-3.4e38f32),
        1 => Just(3.4e38f32),
        1 => Just(f32::MAX),
        1 => Just(f32::MIN_POSITIVE),
        1 => Just(i16::MIN as f32),
        1 => Just(i32::MAX as f32),
        1 => Just(u32::MAX as f32),
        1 => Just(-9999.0f32),
        1 => Just(9000.1f32),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(super::common::proptest_cases(48)))]

    /// Any DEM values: the pipeline ends with a route, no route or a clean refusal; never a
    /// panic (the test would fail).
    #[test]
    fn any_dem_values_end_cleanly(
        (w, h, vals) in (3usize..14, 3usize..14).prop_flat_map(|(w, h)| {
            (Just(w), Just(h), proptest::collection::vec(any_value(), w * h))
        }),
        cell in prop_oneof![Just(30.0f64), Just(90.0), Just(1.0)],
    ) {
        let grid = Grid::from_vec(w, h, vals).unwrap();
        match Terrain::from_grid(grid, cell, 500_000.0, 0.0, Crs::utm(31, true).unwrap(), "p") {
            Ok(t) => {
                prop_assert!(t.elevation().data().iter().all(|v| v.is_nan()
                    || thalweg::terrain::nodata::is_plausible(*v)));
                let _ = fuzzing::pipeline_terrain(&t);
            }
            Err(e) => prop_assert!(!e.to_string().is_empty()),
        }
    }
}

/// Runs `thalweg plan` on the undeclared-nodata regression grid with `extra` flags.
fn plan_cmd(dir: &Path, extra: &[&str]) -> std::process::Output {
    thalweg()
        .current_dir(dir)
        .arg("plan")
        .arg(regression("undeclared_nodata.asc"))
        .args(["--from", "46.005,8.005", "--to", "46.035,8.035"])
        .args(extra)
        .output()
        .unwrap()
}

#[test]
fn outputs_are_checked_before_any_work_and_written_atomically() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("a.geojson"), "old").unwrap();
    // A bad second output leaves the first untouched.
    let out = plan_cmd(dir.path(), &["-o", "a.geojson", "-o", "b.shp"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("'shp'"));
    assert_eq!(
        std::fs::read_to_string(dir.path().join("a.geojson")).unwrap(),
        "old"
    );
    for (target, want) in [
        (dir.path().to_string_lossy().into_owned(), "is a folder"),
        ("/dev/full".to_string(), "not a regular file"),
        ("missing/r.geojson".to_string(), "does not exist"),
    ] {
        if target == "/dev/full" && !Path::new("/dev/full").exists() {
            continue;
        }
        let out = plan_cmd(dir.path(), &["-o", &target]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{target}: {err}");
        assert!(err.contains(want), "{target}: {err}");
    }
    // A good run replaces the old content and leaves no temporary file.
    let out = plan_cmd(dir.path(), &["-o", "a.geojson"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(dir.path().join("a.geojson")).unwrap();
    assert!(text.contains("FeatureCollection"));
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.ends_with(".tmp")), "{names:?}");
    // valleys -o v.kml is refused (it would be GeoJSON in a .kml).
    let out = thalweg()
        .current_dir(dir.path())
        .arg("valleys")
        .arg(regression("undeclared_nodata.asc"))
        .args(["-o", "v.kml"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(!dir.path().join("v.kml").exists());
}

#[test]
fn read_only_folder_keeps_the_old_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("a.geojson");
    std::fs::write(&p, "old").unwrap();
    let mut perm = std::fs::metadata(dir.path()).unwrap().permissions();
    perm.set_readonly(true);
    std::fs::set_permissions(dir.path(), perm.clone()).unwrap();
    // Root ignores folder permissions: nothing to test then.
    let probe = std::fs::write(dir.path().join("probe"), "x").is_ok();
    if !probe {
        let out = plan_cmd(dir.path(), &["-o", "a.geojson"]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(err.contains("cannot create"), "{err}");
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "old");
    } else {
        eprintln!("skipping the read-only case: running as root");
    }
    #[allow(clippy::permissions_set_readonly_false)]
    perm.set_readonly(false);
    std::fs::set_permissions(dir.path(), perm).unwrap();
}

#[test]
fn messages_name_what_the_user_typed() {
    let dir = tempfile::tempdir().unwrap();
    let err = |out: std::process::Output| {
        assert_eq!(out.status.code(), Some(2));
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    // Negative numbers are values, then range-checked.
    let e = err(plan_cmd(
        dir.path(),
        &["--heading", "-90", "--epsilon", "-1", "-o", "r.geojson"],
    ));
    assert!(e.contains("epsilon must be >= 1"), "{e}");
    // Swapped lat/lon.
    let out = thalweg()
        .current_dir(dir.path())
        .arg("plan")
        .arg(regression("undeclared_nodata.asc"))
        .args([
            "--from",
            "8.005,46.005",
            "--to",
            "46.035,8.035",
            "-o",
            "r.geojson",
        ])
        .output()
        .unwrap();
    let e = err(out);
    assert!(
        e.contains("--from 8.005,46.005") && e.contains("swap"),
        "{e}"
    );
    let e = err(plan_cmd(
        dir.path(),
        &["--cell-size", "1e9", "-o", "r.geojson"],
    ));
    assert!(e.contains("--cell-size"), "{e}");
    let e = err(plan_cmd(
        dir.path(),
        &["--sigma-m", "-5", "-o", "r.geojson"],
    ));
    assert!(e.contains("sigma"), "{e}");
    let e = err(plan_cmd(
        dir.path(),
        &["--quality", "perfect", "-o", "r.geojson"],
    ));
    assert!(
        e.contains("--quality must be fast, balanced or best, got 'perfect'"),
        "{e}"
    );
    let e = err(plan_cmd(
        dir.path(),
        &["--planner", "apf", "--quality", "fast", "-o", "r.geojson"],
    ));
    assert!(e.contains("--quality applies to hybrid-astar only"), "{e}");
}

#[test]
fn plan_warns_when_no_valleys_are_found() {
    let dir = tempfile::tempdir().unwrap();
    let out = plan_cmd(
        dir.path(),
        &[
            "--valleys",
            "curvature",
            "--min-curvature",
            "1",
            "-o",
            "r.geojson",
        ],
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("found no valleys") && err.contains("--valleys"),
        "{err}"
    );
    // The summary line says so in words, not as an infinite distance.
    assert!(
        err.contains("valley deviation none (no valleys found)") && !err.contains("inf m"),
        "{err}"
    );
}
