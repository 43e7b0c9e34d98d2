//! Scenario files (TOML): a workspace (DEM file under `THALWEG_DATA`, optional crop, CRS and
//! cell size), named start–goal pairs in WGS 84 lat/lon, the aircraft, valley-detector and
//! planner parameters, and the number of repeats.
//!
//! ```toml
//! name = "ws1-sangabriel"
//! description = "High relief, ~5 km routes"
//! repeats = 3
//! planners = ["hybrid-astar", "dijkstra", "apf", "trrt"]
//!
//! [workspace]
//! dem = "sangabriel_bigtujunga_srtm30m_utm11.tif"
//! crop = { south = 34.255, west = -118.295, north = 34.335, east = -118.085 }
//!
//! [[pairs]]
//! name = "upper-canyon"
//! start = { lat = 34.30642, lon = -118.16110 }
//! goal = { lat = 34.30745, lon = -118.10863 }
//!
//! [aircraft]            # plan::Aircraft, every field optional
//! safety_margin_m = 50.0
//!
//! [valley]              # passed through to the valley detector as a table
//! method = "curvature"
//!
//! [planner_params.trrt] # per-planner tables, passed through by name
//! seed = 7
//! ```
//!
//! Valley and planner parameters are kept as TOML tables ([`toml::Table`]) here and parsed by
//! the code that owns them, so this file format does not depend on every parameter struct.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::grid::{Crs, CrsError};
use crate::plan::{Aircraft, Budget, CostWeights, Endpoint, ObjectiveKind, Problem};
use crate::terrain::{Crop, Terrain, TerrainParams};
use crate::valley::ValleyMap;

/// Most repeats a scenario may ask for.
pub const MAX_REPEATS: usize = 1000;

/// A WGS 84 position in degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LatLon {
    /// Latitude (degrees, north positive).
    pub lat: f64,
    /// Longitude (degrees, east positive).
    pub lon: f64,
}

impl LatLon {
    /// Geodesic distance on the WGS 84 ellipsoid (m).
    pub fn distance_m(&self, other: &LatLon) -> f64 {
        use geographiclib_rs::{Geodesic, InverseGeodesic};
        let s12: f64 = Geodesic::wgs84().inverse(self.lat, self.lon, other.lat, other.lon);
        s12
    }

    fn check(&self, what: &str) -> Result<(), ScenarioError> {
        if !(self.lat.is_finite() && (-90.0..=90.0).contains(&self.lat)) {
            return Err(ScenarioError::Invalid(format!(
                "{what}: latitude {} is not in [-90, 90]",
                self.lat
            )));
        }
        if !(self.lon.is_finite() && (-180.0..=180.0).contains(&self.lon)) {
            return Err(ScenarioError::Invalid(format!(
                "{what}: longitude {} is not in [-180, 180]",
                self.lon
            )));
        }
        Ok(())
    }
}

/// A crop of the DEM: a lat/lon box or a square around a centre.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged, deny_unknown_fields)]
pub enum CropSpec {
    /// A lat/lon box (degrees).
    BBox {
        /// South edge.
        south: f64,
        /// West edge.
        west: f64,
        /// North edge.
        north: f64,
        /// East edge.
        east: f64,
    },
    /// A square of half-side `radius_m` around `(lat, lon)`.
    Center {
        /// Centre latitude.
        lat: f64,
        /// Centre longitude.
        lon: f64,
        /// Half the side (m).
        radius_m: f64,
    },
}

impl CropSpec {
    /// The terrain crop.
    pub fn to_crop(self) -> Crop {
        match self {
            CropSpec::BBox {
                south,
                west,
                north,
                east,
            } => Crop::BBox {
                south,
                west,
                north,
                east,
            },
            CropSpec::Center { lat, lon, radius_m } => Crop::Center { lat, lon, radius_m },
        }
    }

    /// True when `p` lies inside the crop (a centre crop is tested on its bounding square,
    /// approximately: 1° of latitude = 111.32 km).
    pub fn contains(&self, p: &LatLon) -> bool {
        match *self {
            CropSpec::BBox {
                south,
                west,
                north,
                east,
            } => p.lat >= south && p.lat <= north && p.lon >= west && p.lon <= east,
            CropSpec::Center { lat, lon, radius_m } => {
                let dlat = radius_m / 111_320.0;
                let dlon = dlat / lat.to_radians().cos().max(1e-6);
                (p.lat - lat).abs() <= dlat && (p.lon - lon).abs() <= dlon
            }
        }
    }

    fn check(&self) -> Result<(), ScenarioError> {
        match *self {
            CropSpec::BBox {
                south,
                west,
                north,
                east,
            } => {
                LatLon {
                    lat: south,
                    lon: west,
                }
                .check("crop south-west corner")?;
                LatLon {
                    lat: north,
                    lon: east,
                }
                .check("crop north-east corner")?;
                if !(south < north && west < east) {
                    return Err(ScenarioError::Invalid(format!(
                        "crop box must have south < north and west < east, got south {south}, \
                         north {north}, west {west}, east {east}"
                    )));
                }
            }
            CropSpec::Center { lat, lon, radius_m } => {
                LatLon { lat, lon }.check("crop centre")?;
                if !(radius_m.is_finite() && radius_m > 0.0) {
                    return Err(ScenarioError::Invalid(format!(
                        "crop radius_m must be a positive number of metres, got {radius_m}"
                    )));
                }
            }
        }
        Ok(())
    }
}

/// Which DEM and how to build the workspace from it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorkspaceSpec {
    /// DEM file name, relative to the data directory (`THALWEG_DATA`).
    pub dem: String,
    /// CRS for a raster that carries none, e.g. `"EPSG:21781"`.
    #[serde(default)]
    pub crs: Option<String>,
    /// Workspace cell size (m); default close to the native spacing.
    #[serde(default)]
    pub cell_size_m: Option<f64>,
    /// Optional crop.
    #[serde(default)]
    pub crop: Option<CropSpec>,
}

/// A named start–goal pair.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PairSpec {
    /// Short name (used in file names: letters, digits, `-`, `_`).
    pub name: String,
    /// Start position.
    pub start: LatLon,
    /// Goal position.
    pub goal: LatLon,
    /// Start altitude MSL (m); default terrain + safety margin.
    #[serde(default)]
    pub start_alt_m: Option<f64>,
    /// Goal altitude MSL (m); default terrain + safety margin.
    #[serde(default)]
    pub goal_alt_m: Option<f64>,
}

impl PairSpec {
    /// Geodesic start–goal distance (m).
    pub fn distance_m(&self) -> f64 {
        self.start.distance_m(&self.goal)
    }
}

/// Search settings shared by the planners.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SearchSpec {
    /// `"default"` (additive objective) or `"paper"` (the paper's F = G + H).
    pub objective: String,
    /// Seed for randomised planners.
    pub seed: u64,
    /// Node/iteration budget.
    pub max_expansions: usize,
    /// Time budget per run (s).
    pub max_time_s: f64,
}

impl Default for SearchSpec {
    fn default() -> Self {
        let b = Budget::default();
        Self {
            objective: "default".into(),
            seed: 1,
            max_expansions: b.max_expansions,
            max_time_s: b.max_time_s,
        }
    }
}

/// A scenario file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name (used for the output folder).
    pub name: String,
    /// What the scenario is for.
    #[serde(default)]
    pub description: String,
    /// The workspace.
    pub workspace: WorkspaceSpec,
    /// Start–goal pairs.
    pub pairs: Vec<PairSpec>,
    /// Aircraft limits (defaults for missing fields).
    #[serde(default)]
    pub aircraft: Aircraft,
    /// Weights of the default objective.
    #[serde(default)]
    pub weights: CostWeights,
    /// Objective, seed and budgets.
    #[serde(default)]
    pub search: SearchSpec,
    /// Valley-detector parameters, passed through as a table.
    #[serde(default)]
    pub valley: toml::Table,
    /// Planner names, in table order.
    pub planners: Vec<String>,
    /// Per-planner parameter tables, keyed by planner name.
    #[serde(default)]
    pub planner_params: BTreeMap<String, toml::Table>,
    /// Runs per planner and pair (times are medians over the repeats).
    #[serde(default = "one")]
    pub repeats: usize,
}

fn one() -> usize {
    1
}

/// Errors from reading or using a scenario.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file cannot be read.
    #[error("{path}: cannot read scenario: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The TOML does not parse or does not match the schema.
    #[error("{path}: {message}")]
    Parse {
        /// The file (empty for text).
        path: PathBuf,
        /// The parser's message (with line and column).
        message: String,
    },
    /// A value is out of range or inconsistent.
    #[error("invalid scenario: {0}")]
    Invalid(String),
    /// A CRS name is not understood.
    #[error("scenario workspace CRS: {0}")]
    Crs(#[from] CrsError),
    /// A pair point lies outside the workspace or over no-fly terrain.
    #[error("pair '{pair}': {what} ({lat:.5}, {lon:.5}) {why}")]
    PointOutside {
        /// The pair.
        pair: String,
        /// `start` or `goal`.
        what: &'static str,
        /// Latitude.
        lat: f64,
        /// Longitude.
        lon: f64,
        /// What is wrong.
        why: String,
    },
}

fn valid_name(s: &str) -> bool {
    !s.is_empty()
        && s.len() <= 64
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
}

impl Scenario {
    /// Parses and validates scenario TOML.
    pub fn from_toml(text: &str) -> Result<Scenario, ScenarioError> {
        Self::parse(text, Path::new(""))
    }

    /// Reads, parses and validates a scenario file.
    pub fn load(path: impl AsRef<Path>) -> Result<Scenario, ScenarioError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    fn parse(text: &str, path: &Path) -> Result<Scenario, ScenarioError> {
        let s: Scenario = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        s.validate()?;
        Ok(s)
    }

    /// Checks names, ranges and consistency.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        let bad = |m: String| Err(ScenarioError::Invalid(m));
        if !valid_name(&self.name) {
            return bad(format!(
                "name '{}' must be 1-64 letters, digits, '-' or '_'",
                self.name
            ));
        }
        if self.workspace.dem.trim().is_empty() {
            return bad("workspace.dem is empty".into());
        }
        if let Some(c) = &self.workspace.crs {
            Crs::parse(c)?;
        }
        if let Some(cs) = self.workspace.cell_size_m
            && !(cs.is_finite() && cs > 0.0)
        {
            return bad(format!(
                "workspace.cell_size_m must be a positive number of metres, got {cs}"
            ));
        }
        if let Some(c) = &self.workspace.crop {
            c.check()?;
        }
        if self.pairs.is_empty() {
            return bad("a scenario needs at least one [[pairs]] entry".into());
        }
        let mut names = std::collections::BTreeSet::new();
        for p in &self.pairs {
            if !valid_name(&p.name) {
                return bad(format!(
                    "pair name '{}' must be 1-64 letters, digits, '-' or '_'",
                    p.name
                ));
            }
            if !names.insert(p.name.as_str()) {
                return bad(format!("pair name '{}' is used twice", p.name));
            }
            p.start.check(&format!("pair '{}' start", p.name))?;
            p.goal.check(&format!("pair '{}' goal", p.name))?;
            if p.start == p.goal {
                return bad(format!("pair '{}': start and goal are the same", p.name));
            }
            for (what, alt) in [("start_alt_m", p.start_alt_m), ("goal_alt_m", p.goal_alt_m)] {
                if let Some(a) = alt
                    && !a.is_finite()
                {
                    return bad(format!("pair '{}': {what} is not finite", p.name));
                }
            }
            if let Some(c) = &self.workspace.crop {
                for (what, q) in [("start", &p.start), ("goal", &p.goal)] {
                    if !c.contains(q) {
                        return bad(format!(
                            "pair '{}': {what} ({}, {}) lies outside the workspace crop",
                            p.name, q.lat, q.lon
                        ));
                    }
                }
            }
        }
        self.aircraft
            .validate()
            .map_err(|e| ScenarioError::Invalid(e.to_string()))?;
        self.weights
            .validate()
            .map_err(|e| ScenarioError::Invalid(format!("weights: {e}")))?;
        self.objective()?;
        if self.search.max_expansions == 0 {
            return bad("search.max_expansions must be at least 1".into());
        }
        if !(self.search.max_time_s.is_finite() && self.search.max_time_s > 0.0) {
            return bad(format!(
                "search.max_time_s must be positive, got {}",
                self.search.max_time_s
            ));
        }
        if self.planners.is_empty() {
            return bad("planners is empty: name at least one planner".into());
        }
        let mut seen = std::collections::BTreeSet::new();
        for p in &self.planners {
            if !seen.insert(p.as_str()) {
                return bad(format!("planner '{p}' is listed twice"));
            }
        }
        for k in self.planner_params.keys() {
            if !seen.contains(k.as_str()) {
                return bad(format!(
                    "planner_params.{k} is given but '{k}' is not in planners {:?}",
                    self.planners
                ));
            }
        }
        if self.repeats == 0 || self.repeats > MAX_REPEATS {
            return bad(format!(
                "repeats must be in 1..={MAX_REPEATS}, got {}",
                self.repeats
            ));
        }
        Ok(())
    }

    /// The objective variant named by `search.objective`.
    pub fn objective(&self) -> Result<ObjectiveKind, ScenarioError> {
        match self.search.objective.as_str() {
            "default" => Ok(ObjectiveKind::Default),
            "paper" => Ok(ObjectiveKind::Paper),
            o => Err(ScenarioError::Invalid(format!(
                "search.objective '{o}' is not one of \"default\", \"paper\""
            ))),
        }
    }

    /// Where the DEM is, given the data directory.
    pub fn dem_path(&self, data_dir: &Path) -> PathBuf {
        data_dir.join(&self.workspace.dem)
    }

    /// The CRS named for a raster without one.
    pub fn crs(&self) -> Result<Option<Crs>, ScenarioError> {
        Ok(self.workspace.crs.as_deref().map(Crs::parse).transpose()?)
    }

    /// Terrain parameters (crop, cell size; default nodata policy).
    pub fn terrain_params(&self) -> TerrainParams {
        TerrainParams {
            cell_size_m: self.workspace.cell_size_m,
            crop: self.workspace.crop.map(CropSpec::to_crop),
            ..TerrainParams::default()
        }
    }

    /// The search budget.
    pub fn budget(&self) -> Budget {
        Budget {
            max_expansions: self.search.max_expansions,
            max_time_s: self.search.max_time_s,
        }
    }

    /// The planning problem of one pair on a built workspace. Fails when a point is outside the
    /// workspace or over no-fly (nodata) terrain.
    pub fn problem<'a>(
        &self,
        pair: &PairSpec,
        terrain: &'a Terrain,
        valleys: &'a ValleyMap,
    ) -> Result<Problem<'a>, ScenarioError> {
        let endpoint = |what: &'static str, p: &LatLon, alt: Option<f64>| {
            let outside = |why: String| ScenarioError::PointOutside {
                pair: pair.name.clone(),
                what,
                lat: p.lat,
                lon: p.lon,
                why,
            };
            let (x, y) = terrain
                .from_latlon(p.lat, p.lon)
                .map_err(|e| outside(e.to_string()))?;
            if !terrain.contains(x, y) {
                let (w, h) = terrain.extent();
                return Err(outside(format!(
                    "is outside the workspace (at {x:.0} m, {y:.0} m; workspace is {w:.0} m x {h:.0} m)"
                )));
            }
            if !terrain.is_flyable(x, y) {
                return Err(outside("is over no-fly (nodata) terrain".into()));
            }
            Ok(Endpoint {
                x,
                y,
                z: alt,
                heading: None,
            })
        };
        Ok(Problem {
            terrain,
            valleys,
            aircraft: self.aircraft,
            start: endpoint("start", &pair.start, pair.start_alt_m)?,
            goal: endpoint("goal", &pair.goal, pair.goal_alt_m)?,
            objective: self.objective()?,
            weights: self.weights,
            budget: self.budget(),
            seed: self.search.seed,
            exposure: None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINIMAL: &str = r#"
name = "t"
planners = ["a", "b"]
[workspace]
dem = "x.hgt"
[[pairs]]
name = "p1"
start = { lat = 1.0, lon = 2.0 }
goal = { lat = 1.1, lon = 2.1 }
"#;

    #[test]
    fn minimal_scenario_takes_defaults() {
        let s = Scenario::from_toml(MINIMAL).unwrap();
        assert_eq!(s.repeats, 1);
        assert_eq!(s.aircraft, Aircraft::default());
        assert_eq!(s.objective().unwrap(), ObjectiveKind::Default);
        assert!(s.workspace.crop.is_none());
        let d = s.pairs[0].distance_m();
        assert!((d - 15_650.0).abs() < 200.0, "{d}");
    }

    #[test]
    fn crops_parse_in_both_forms() {
        let t = MINIMAL.replace(
            "dem = \"x.hgt\"",
            "dem = \"x.hgt\"\ncrop = { south = 0.5, west = 1.5, north = 1.5, east = 2.5 }",
        );
        let s = Scenario::from_toml(&t).unwrap();
        assert!(matches!(s.workspace.crop, Some(CropSpec::BBox { .. })));
        let t = MINIMAL.replace(
            "dem = \"x.hgt\"",
            "dem = \"x.hgt\"\ncrop = { lat = 1.05, lon = 2.05, radius_m = 20000.0 }",
        );
        let s = Scenario::from_toml(&t).unwrap();
        assert!(matches!(
            s.terrain_params().crop,
            Some(Crop::Center { radius_m, .. }) if radius_m == 20000.0
        ));
    }

    #[test]
    fn bad_scenarios_are_rejected_with_a_reason() {
        let cases = [
            (MINIMAL.replace("lat = 1.0", "lat = 91.0"), "latitude"),
            (MINIMAL.replace("[\"a\", \"b\"]", "[]"), "planners is empty"),
            (MINIMAL.replace("[\"a\", \"b\"]", "[\"a\", \"a\"]"), "twice"),
            (format!("{MINIMAL}repeats = 0\n"), "repeats"),
            (
                format!("{MINIMAL}[planner_params.c]\nx = 1\n"),
                "not in planners",
            ),
            (
                format!("{MINIMAL}[search]\nobjective = \"best\"\n"),
                "objective",
            ),
            (
                format!("{MINIMAL}[aircraft]\nmax_bank_deg = 95.0\n"),
                "max_bank_deg",
            ),
            (format!("{MINIMAL}colour = 3\n"), "colour"),
            (
                MINIMAL.replace(
                    "dem = \"x.hgt\"",
                    "dem = \"x.hgt\"\ncrop = { south = 0.0, west = 0.0, north = 0.5, east = 0.5 }",
                ),
                "outside the workspace crop",
            ),
            (
                MINIMAL.replace(
                    "goal = { lat = 1.1, lon = 2.1 }",
                    "goal = { lat = 1.0, lon = 2.0 }",
                ),
                "same",
            ),
        ];
        for (text, want) in cases {
            let e = Scenario::from_toml(&text).unwrap_err().to_string();
            assert!(e.contains(want), "expected '{want}' in: {e}");
        }
    }

    #[test]
    fn problems_convert_points_and_reject_outside_ones() {
        let t = Terrain::from_fn(50, 50, 100.0, "flat", |_, _| 10.0).unwrap();
        let vm = ValleyMap::from_mask(
            &t,
            crate::grid::Grid::new(50, 50, false),
            crate::grid::Grid::new(50, 50, 0.0),
            "none",
        );
        let (la, lo) = t.to_latlon(500.0, 600.0).unwrap();
        let (lb, lb2) = t.to_latlon(4000.0, 4200.0).unwrap();
        let text = format!(
            "name = \"t\"\nplanners = [\"a\"]\n[workspace]\ndem = \"m\"\n[[pairs]]\nname = \"p\"\n\
             start = {{ lat = {la}, lon = {lo} }}\ngoal = {{ lat = {lb}, lon = {lb2} }}\n\
             goal_alt_m = 300.0\n"
        );
        let s = Scenario::from_toml(&text).unwrap();
        let p = s.problem(&s.pairs[0], &t, &vm).unwrap();
        assert!((p.start.x - 500.0).abs() < 1e-3 && (p.start.y - 600.0).abs() < 1e-3);
        assert!((p.goal.x - 4000.0).abs() < 1e-3 && p.goal.z == Some(300.0));
        let mut far = s.pairs[0].clone();
        far.goal = LatLon {
            lat: la + 1.0,
            lon: lo,
        };
        let e = s.problem(&far, &t, &vm).unwrap_err().to_string();
        assert!(e.contains("outside the workspace"), "{e}");
    }
}
