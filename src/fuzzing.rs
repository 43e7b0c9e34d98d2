//! Entry points shared by the fuzz targets (`fuzz/`), the regression replay and the property
//! tests: a DEM reader on raw bytes, and the whole pipeline (bytes → DEM → workspace → valleys
//! → plan) on a small crop. Every function returns `Ok` or a clean error; a panic, hang or
//! giant allocation anywhere behind them is a bug.

use std::path::Path;

use crate::dem::{Dem, DemError, DemFormat};
use crate::grid::{Crs, Grid};
use crate::plan::{Budget, Problem, registry};
use crate::progress::NoProgress;
use crate::terrain::{Terrain, TerrainParams};
use crate::valley::{self, ValleyParams};

/// Largest side (cells) of the crop [`pipeline`] plans on, so one run stays short.
pub const PIPELINE_CROP: usize = 48;

/// How a pipeline run ended, in the CLI's exit-code terms.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// A route was planned (exit 0).
    Route,
    /// The planner ran and found no route (exit 1).
    NoRoute,
    /// The input or a parameter was refused with an error (exit 2).
    Refused,
}

/// Reads `bytes` as a DEM of `format` (the readers behind [`crate::dem::open`]); `name` stands
/// in for the file name in messages and extension-based decisions.
pub fn read_dem(format: DemFormat, name: &str, bytes: &[u8]) -> Result<Dem, DemError> {
    let path = Path::new(name);
    let (mut dem, file_crs) = match format {
        DemFormat::GeoTiff => crate::dem::geotiff::read(path, bytes)?,
        DemFormat::Hgt => crate::dem::hgt::read(path, bytes)?,
        DemFormat::EsriAscii => crate::dem::asc::read(path, bytes)?,
        DemFormat::Npz => crate::dem::npz::read(path, bytes)?,
        DemFormat::Memory => {
            return Err(DemError::UnknownFormat {
                path: path.to_path_buf(),
                detail: "in-memory DEMs have no file format".into(),
            });
        }
    };
    use crate::dem::read::FileCrs;
    dem.crs = match file_crs {
        FileCrs::Known(c) | FileCrs::Assumed(c, _) => Some(c),
        FileCrs::Absent => Some(Crs::wgs84()),
        FileCrs::Unresolved(e) => return Err(e),
    };
    crate::dem::read::check_georeference(&dem).map_err(|reason| DemError::Corrupt {
        path: path.to_path_buf(),
        reason,
    })?;
    Ok(dem)
}

/// Detects the format of `bytes` like [`crate::dem::open`] (magic bytes, then the extension
/// of `name`) and reads them.
pub fn read_any(name: &str, bytes: &[u8]) -> Result<Dem, DemError> {
    let format = crate::dem::read::detect(Path::new(name), &bytes[..bytes.len().min(512)])
        .ok_or_else(|| DemError::UnknownFormat {
            path: name.into(),
            detail: "no known magic bytes or extension".into(),
        })?;
    read_dem(format, name, bytes)
}

/// The north-west `PIPELINE_CROP`² cells of `dem` (same georeference: the transform names the
/// north-west corner).
pub fn crop_nw(dem: &Dem) -> Dem {
    let (w, h) = (dem.elevation.width(), dem.elevation.height());
    let (cw, ch) = (w.min(PIPELINE_CROP), h.min(PIPELINE_CROP));
    let mut data = Vec::with_capacity(cw * ch);
    for r in 0..ch {
        data.extend_from_slice(&dem.elevation.row(r)[..cw]);
    }
    let mut out = dem.clone();
    out.elevation = Grid::from_vec(cw, ch, data).expect("crop size");
    out
}

/// Runs the pipeline on `dem` cropped to [`PIPELINE_CROP`] cells: workspace (default
/// parameters), valleys (the default detector), Hybrid A* between two points a quarter and
/// three quarters along the diagonal, with a small budget.
pub fn pipeline_dem(dem: &Dem) -> Outcome {
    let dem = crop_nw(dem);
    let Ok(terrain) = Terrain::from_dem(&dem, &TerrainParams::default(), &mut NoProgress) else {
        return Outcome::Refused;
    };
    pipeline_terrain(&terrain)
}

/// Valleys and a Hybrid A* plan on `terrain` (see [`pipeline_dem`]).
pub fn pipeline_terrain(terrain: &Terrain) -> Outcome {
    let Ok(valleys) = valley::detect(terrain, &ValleyParams::default(), &mut NoProgress) else {
        return Outcome::Refused;
    };
    let (wm, hm) = terrain.extent();
    let mut problem = Problem::new(
        terrain,
        &valleys,
        (0.25 * wm, 0.25 * hm),
        (0.75 * wm, 0.75 * hm),
    );
    problem.budget = Budget {
        max_expansions: 20_000,
        max_time_s: 5.0,
    };
    let planner = registry::by_name("hybrid-astar", None).expect("built-in planner");
    match planner.plan(&problem, &mut NoProgress) {
        Ok(route) => {
            // The metrics (and the flyability checker) run on every route the CLI writes.
            let _ = crate::metrics::evaluate(&route, terrain, &valleys, &problem.aircraft);
            Outcome::Route
        }
        Err(e) if e.is_outcome() => Outcome::NoRoute,
        Err(_) => Outcome::Refused,
    }
}

/// Bytes → DEM (any format, see [`read_any`]) → [`pipeline_dem`].
pub fn pipeline(name: &str, bytes: &[u8]) -> Outcome {
    match read_any(name, bytes) {
        Ok(dem) => pipeline_dem(&dem),
        Err(_) => Outcome::Refused,
    }
}

/// Largest side (cells) of the synthetic workspace [`text_input`] plans missions on.
pub const MISSION_CROP: usize = 40;

/// The user's text inputs other than DEMs, chosen by the first byte: a mission file (TOML or
/// GeoJSON), a no-fly GeoJSON, a threats GeoJSON, a GDAL VRT, or one of the one-line specs
/// (`--threat`, `--departure`, an aircraft file). What parses is then used as the CLI would:
/// a mission is planned through its via-points and zones on a small synthetic workspace around
/// its start (rolling terrain, [`MISSION_CROP`]² cells of 1″), the route checked and reduced to
/// a mission; zones are projected and rasterised onto that workspace and a chord tested
/// against them; threats are placed on it.
pub fn text_input(bytes: &[u8]) -> Outcome {
    let Some((&which, rest)) = bytes.split_first() else {
        return Outcome::Refused;
    };
    let Ok(text) = std::str::from_utf8(rest) else {
        return Outcome::Refused;
    };
    match which % 8 {
        0 => mission_text(text, "mission.toml"),
        1 => mission_text(text, "mission.geojson"),
        2 => zones_text(text),
        3 => threats_text(text),
        4 => match crate::source::vrt::parse(Path::new("mosaic.vrt"), text) {
            Ok(_) => Outcome::Route,
            Err(_) => Outcome::Refused,
        },
        5 => match crate::visibility::Threat::parse(text, "T1") {
            Ok(t) => threat_on_terrain(&[t]),
            Err(_) => Outcome::Refused,
        },
        6 => match crate::mission::timing::parse_iso8601(text) {
            Ok(t) => {
                let _ = crate::mission::timing::format_utc(t);
                Outcome::Route
            }
            Err(_) => Outcome::Refused,
        },
        _ => match crate::plan::Aircraft::from_toml(text) {
            Ok(a) if a.validate().is_ok() => Outcome::Route,
            _ => Outcome::Refused,
        },
    }
}

/// A small rolling workspace (about 1.2 km square) whose centre is `(lat, lon)`, clamped to
/// latitudes UTM covers; `None` where no workspace can be built there.
fn terrain_around(lat: f64, lon: f64) -> Option<Terrain> {
    let n = MISSION_CROP;
    let step = 1.0 / 3600.0;
    let lat = lat.clamp(-80.0 + n as f64 * step, 80.0 - n as f64 * step);
    let lon = lon.clamp(-180.0 + n as f64 * step, 180.0 - n as f64 * step);
    let mut elevation = Grid::new(n, n, 0.0f32);
    for r in 0..n {
        for c in 0..n {
            let (u, v) = (c as f64 / n as f64, r as f64 / n as f64);
            let z = 500.0
                + 60.0 * (std::f64::consts::TAU * u).sin() * (std::f64::consts::PI * v).cos()
                + 40.0 * (u - 0.5).abs();
            *elevation.at_mut(c, r) = z as f32;
        }
    }
    let half = n as f64 * step / 2.0;
    let dem = Dem {
        elevation,
        transform: crate::grid::GeoTransform::north_up(lon - half, lat + half, step, step),
        crs: Some(Crs::wgs84()),
        nodata: None,
        pixel_is: crate::grid::PixelIs::Area,
        format: DemFormat::Memory,
        sample_type: "float32".into(),
        path: Default::default(),
    };
    Terrain::from_dem(&dem, &TerrainParams::default(), &mut NoProgress).ok()
}

fn mission_text(text: &str, name: &str) -> Outcome {
    use crate::mission::{airspace::Zones, file, legs};
    let Ok(m) = file::parse(text, name) else {
        return Outcome::Refused;
    };
    let Ok(aircraft) = m.aircraft_or(crate::plan::Aircraft::default()) else {
        return Outcome::Refused;
    };
    let Some(mut terrain) = terrain_around(m.start.lat, m.start.lon) else {
        return Outcome::Refused;
    };
    let Ok(zones) = Zones::project(&terrain, &m.no_fly) else {
        return Outcome::Refused;
    };
    terrain.set_airspace(zones);
    let endpoint = |s: &file::Stop| -> Option<crate::plan::Endpoint> {
        let (x, y) = terrain.from_latlon(s.lat, s.lon).ok()?;
        (terrain.contains(x, y) && terrain.is_flyable(x, y)).then_some(crate::plan::Endpoint {
            x,
            y,
            z: s.alt_m,
            heading: s.heading_deg.map(f64::to_radians),
        })
    };
    let (Some(start), Some(goal)) = (endpoint(&m.start), endpoint(&m.goal)) else {
        return Outcome::Refused;
    };
    let Some(via) = m.waypoints.iter().map(endpoint).collect::<Option<Vec<_>>>() else {
        return Outcome::Refused;
    };
    let Ok(valleys) = valley::detect(&terrain, &ValleyParams::default(), &mut NoProgress) else {
        return Outcome::Refused;
    };
    let mut problem = Problem::new(&terrain, &valleys, (start.x, start.y), (goal.x, goal.y));
    problem.start = start;
    problem.goal = goal;
    problem.aircraft = aircraft;
    problem.budget = Budget {
        max_expansions: 20_000,
        max_time_s: 5.0,
    };
    let planner = registry::by_name("hybrid-astar", None).expect("built-in planner");
    match legs::plan_through(planner.as_ref(), &problem, &via, &mut NoProgress) {
        Ok(whole) => {
            let _ = crate::metrics::evaluate(&whole.route, &terrain, &valleys, &aircraft);
            let params = crate::mission::reduce::ReduceParams::for_aircraft(&aircraft);
            let _ = crate::mission::reduce::reduce(&whole.route, &terrain, &aircraft, &params);
            Outcome::Route
        }
        Err(e) if e.is_outcome() => Outcome::NoRoute,
        Err(_) => Outcome::Refused,
    }
}

fn zones_text(text: &str) -> Outcome {
    use crate::mission::airspace::{self, Zones};
    let Ok(zones) = airspace::parse_geojson(text, "zones.geojson") else {
        return Outcome::Refused;
    };
    let (lat, lon) = zones
        .iter()
        .flat_map(|z| z.polygons.iter().flatten().flatten())
        .next()
        .copied()
        .unwrap_or((46.0, 8.0));
    let Some(mut terrain) = terrain_around(lat, lon) else {
        return Outcome::Refused;
    };
    let Ok(projected) = Zones::project(&terrain, &zones) else {
        return Outcome::Refused;
    };
    let (w, h) = terrain.extent();
    let chord = [[0.1 * w, 0.2 * h, 520.0], [0.9 * w, 0.7 * h, 700.0]];
    let _ = projected.first_entry(&chord, &|x, y| terrain.elevation_at(x, y));
    terrain.set_airspace(projected);
    Outcome::Route
}

fn threats_text(text: &str) -> Outcome {
    match crate::visibility::Threat::from_geojson(text, 1) {
        Ok(ts) => threat_on_terrain(&ts),
        Err(_) => Outcome::Refused,
    }
}

/// Places `threats` (at most 8) on a workspace around the first one.
fn threat_on_terrain(threats: &[crate::visibility::Threat]) -> Outcome {
    let Some(first) = threats.first() else {
        return Outcome::Refused;
    };
    let Some(terrain) = terrain_around(first.lat, first.lon) else {
        return Outcome::Refused;
    };
    for t in threats.iter().take(8) {
        let _ = t.site(&terrain);
    }
    Outcome::Route
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `fuzz/seeds/text_input/<selector>-<name>`, behind its selector byte, as
    /// `fuzz/make_seeds.py` writes the fuzzer's seed corpus.
    fn seed(name: &str, text: &str) -> Vec<u8> {
        let sel = name.as_bytes()[0] - b'0';
        let mut v = vec![sel];
        v.extend_from_slice(text.as_bytes());
        v
    }

    macro_rules! seeds {
        ($($name:literal),* $(,)?) => {
            [$(($name, include_str!(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/fuzz/seeds/text_input/",
                $name
            )))),*]
        };
    }

    #[test]
    fn every_text_seed_is_read_and_used() {
        for (name, text) in seeds!(
            "0-mission.toml",
            "1-mission.geojson",
            "2-zones.geojson",
            "3-threats.geojson",
            "4-mosaic.vrt",
            "5-threat.txt",
            "6-departure.txt",
            "7-aircraft.toml",
        ) {
            assert_eq!(text_input(&seed(name, text)), Outcome::Route, "{name}");
        }
    }

    #[test]
    fn broken_text_inputs_are_refused() {
        for (sel, text) in [
            (0u8, "[start]\nlat = 1\n"),
            (1, "{\"type\":\"FeatureCollection\",\"features\":[{}]}"),
            (
                2,
                "{\"type\":\"Polygon\",\"coordinates\":[[[1e308,1e308]]]}",
            ),
            (3, "[]"),
            (4, "<VRTDataset rasterXSize=\"-1\"/>"),
            (5, "91,0"),
            (6, "2026-02-30"),
            (7, "max_climb_deg = -3"),
        ] {
            let mut v = vec![sel];
            v.extend_from_slice(text.as_bytes());
            assert_eq!(text_input(&v), Outcome::Refused, "{sel}: {text}");
        }
        assert_eq!(text_input(&[]), Outcome::Refused);
        assert_eq!(text_input(&[0, 0xff, 0xfe]), Outcome::Refused);
    }
}
