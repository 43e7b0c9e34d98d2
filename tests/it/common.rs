//! Shared helpers: the real-data directory and the `thalweg` binary.

use std::path::PathBuf;

/// The real DEM directory (`THALWEG_DATA`, default `../shared/dem`). Returns `None` (and prints
/// why) when it is absent; under `CI=true` an absent directory fails the test instead.
pub fn data_dir() -> Option<PathBuf> {
    let dir = thalweg::data_dir();
    if dir.is_dir() {
        return Some(dir);
    }
    let msg = format!(
        "real DEM directory {} not found (set THALWEG_DATA to the folder with the shared tiles)",
        dir.display()
    );
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("{msg}; under CI=true the real-data tests must run");
    }
    eprintln!("skipping: {msg}");
    None
}

/// Path of one real DEM file, or `None` (with the reason printed) when the directory is absent.
#[allow(dead_code)]
pub fn dem(name: &str) -> Option<PathBuf> {
    let p = data_dir()?.join(name);
    assert!(
        p.is_file(),
        "{} is missing from the data directory",
        p.display()
    );
    Some(p)
}

/// A `Command` for the built `thalweg` binary.
#[allow(dead_code)]
pub fn thalweg() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_thalweg"))
}

/// A scenario (`scenarios/<file>`, e.g. `ws1-sangabriel.toml`) and its workspace terrain, built
/// from the DEM in the data folder; `None` when the folder is absent.
pub fn scenario_terrain(
    file: &str,
) -> Option<(thalweg::experiment::Scenario, thalweg::terrain::Terrain)> {
    let dir = data_dir()?;
    let scenario = thalweg::experiment::Scenario::load(format!(
        "{}/scenarios/{file}",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    let dem = thalweg::dem::open_with(
        scenario.dem_path(&dir),
        &thalweg::dem::OpenOptions {
            crs: scenario.crs().unwrap(),
            z_unit: None,
        },
    )
    .unwrap();
    let terrain = thalweg::terrain::Terrain::from_dem(
        &dem,
        &scenario.terrain_params(),
        &mut thalweg::progress::NoProgress,
    )
    .unwrap();
    Some((scenario, terrain))
}

/// The number of cases of a property test: `PROPTEST_CASES` when set (a config that names its
/// cases, as `ProptestConfig { cases: 8, .. }` does, would otherwise ignore the variable), else
/// `default`.
#[allow(dead_code)]
pub fn proptest_cases(default: u32) -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}
