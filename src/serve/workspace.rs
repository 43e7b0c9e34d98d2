//! The server's sources and their prepared workspaces.
//!
//! Each source (a DEM file, a mosaic, a VRT or a COG through [`crate::source::Source`], or the
//! embedded synthetic demo terrain) is read once at start and
//! given a *base* workspace: the whole source at its native cell size when that fits
//! [`Limits::max_workspace_cells`](super::Limits::max_workspace_cells), else a coarser overview
//! (used for tiles, profiles and valleys only). Plans on a base at native resolution use it
//! directly; plans on a larger source get a workspace cropped around their points at the native
//! cell size, kept in an LRU of [`Limits::workspace_cache`](super::Limits::workspace_cache)
//! entries and reused by every later plan whose points it contains with a margin. Every
//! workspace carries its valley map, so a re-plan in a loaded area is a search only.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use crate::dem::OpenOptions;
use crate::grid::{Crs, Grid};
use crate::progress::Progress;
use crate::source::{Source as DemSource, SourceOptions};
use crate::terrain::synthetic::{self, SyntheticParams};
use crate::terrain::{Crop, Terrain, TerrainParams, hillshade};
use crate::valley::{self, ValleyMap, ValleyParams};
use crate::visibility::{Masking, MaskingField, SweepParams, Threat, VisibilityError};

use super::{Limits, ServeError};

/// One source the server plans on, fixed at start.
#[derive(Debug, Clone, PartialEq)]
pub enum SourceSpec {
    /// The embedded synthetic terrain of `thalweg demo` with this seed.
    Demo {
        /// Terrain seed.
        seed: u64,
    },
    /// A DEM file (GeoTIFF, `.hgt`, `.asc`, `.npz`).
    File {
        /// The file.
        path: PathBuf,
        /// CRS for a raster that carries none (e.g. `EPSG:21781`).
        crs: Option<String>,
    },
    /// Any source `thalweg plan` takes, read through [`crate::source::Source`]: one file,
    /// several files (one mosaic), a folder (the mosaic of its DEMs), a GDAL VRT, or the URL
    /// of a cloud-optimised GeoTIFF (`http(s)://`, `s3://`) read by range requests.
    Inputs {
        /// The inputs, as `thalweg plan` takes them.
        inputs: Vec<PathBuf>,
        /// CRS for rasters that carry none (e.g. `EPSG:21781`).
        crs: Option<String>,
        /// How remote sources are read (tile cache folder, HTTP timeout).
        remote: SourceOptions,
    },
}

impl SourceSpec {
    /// The demo terrain with the demo's default seed.
    pub fn demo() -> Self {
        SourceSpec::Demo {
            seed: SyntheticParams::default().seed,
        }
    }

    fn label(&self) -> String {
        match self {
            SourceSpec::Demo { seed } => format!("demo (seed {seed})"),
            SourceSpec::File { path, .. } => path.display().to_string(),
            SourceSpec::Inputs { inputs, .. } => match inputs.as_slice() {
                [one] => one.display().to_string(),
                [first, rest @ ..] => format!("{} (+{} files)", first.display(), rest.len()),
                [] => "(no input)".into(),
            },
        }
    }
}

/// What kind of source `inputs` are: `file`, `mosaic` (several files or a folder), `vrt` or
/// `cog` (a URL).
fn kind_of(inputs: &[PathBuf]) -> &'static str {
    match inputs {
        [one] if crate::source::is_url(one) => "cog",
        [one] if one.is_dir() => "mosaic",
        [one]
            if one
                .extension()
                .and_then(|e| e.to_str())
                .is_some_and(|e| e.eq_ignore_ascii_case("vrt")) =>
        {
            "vrt"
        }
        [_] => "file",
        _ => "mosaic",
    }
}

/// The name a source is shown by: the file's (or folder's, or URL's last segment's) stem, and
/// how many more files a mosaic of several has.
fn name_of(inputs: &[PathBuf]) -> String {
    let Some(first) = inputs.first() else {
        return "dem".into();
    };
    let stem = if crate::source::is_url(first) {
        let s = first.to_string_lossy();
        let last = s.trim_end_matches('/').rsplit('/').next().unwrap_or("cog");
        let last = last.split(['?', '#']).next().unwrap_or(last);
        last.rsplit_once('.').map_or(last, |(a, _)| a).to_string()
    } else {
        first
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "dem".into())
    };
    match inputs.len() {
        0 | 1 => stem,
        n => format!("{stem}+{}", n - 1),
    }
}

/// A terrain workspace with its valley map.
#[derive(Debug)]
pub(crate) struct Workspace {
    pub(crate) terrain: Terrain,
    pub(crate) valleys: ValleyMap,
    /// Wall time to build terrain + valleys (s).
    pub(crate) build_s: f64,
    /// Per-goal preprocessing of Hybrid A* plans on this workspace (unmodified terrain only),
    /// so a re-plan with a moved start is a search.
    pub(crate) heuristics: crate::plan::hybrid_astar::HeuristicCache,
    /// Masking fields of the threats plans on this workspace were given.
    masking: MaskingCache,
}

/// What a masking field depends on: the threat's latitude, longitude, eye height above ground
/// and range (the bits of each; the sweep parameters are the server's, fixed). Name and weight
/// are not part of it ([`MaskingField::relabelled`]).
type ThreatKey = [u64; 4];

fn threat_key(t: &Threat) -> ThreatKey {
    [
        t.lat.to_bits(),
        t.lon.to_bits(),
        t.height_agl_m.to_bits(),
        t.range_m.to_bits(),
    ]
}

/// The masking fields computed on one workspace, most recently used first, at most
/// `max_bytes` of them (a field larger than that is not kept).
#[derive(Debug)]
struct MaskingCache {
    fields: Mutex<Vec<(ThreatKey, Arc<MaskingField>)>>,
    max_bytes: usize,
}

impl MaskingCache {
    fn new(max_bytes: usize) -> Self {
        Self {
            fields: Mutex::new(Vec::new()),
            max_bytes,
        }
    }

    fn get(&self, key: &ThreatKey) -> Option<Arc<MaskingField>> {
        let mut g = self.fields.lock().unwrap_or_else(|p| p.into_inner());
        let i = g.iter().position(|(k, _)| k == key)?;
        let entry = g.remove(i);
        let f = entry.1.clone();
        g.insert(0, entry);
        Some(f)
    }

    fn put(&self, key: ThreatKey, field: Arc<MaskingField>) {
        if field.heap_bytes() > self.max_bytes {
            return;
        }
        let mut g = self.fields.lock().unwrap_or_else(|p| p.into_inner());
        g.retain(|(k, _)| *k != key);
        g.insert(0, (key, field));
        let mut total = 0usize;
        let keep = g
            .iter()
            .take_while(|(_, f)| {
                total += f.heap_bytes();
                total <= self.max_bytes
            })
            .count();
        g.truncate(keep.max(1));
    }

    /// Fields kept and their bytes.
    fn stats(&self) -> (usize, usize) {
        let g = self.fields.lock().unwrap_or_else(|p| p.into_inner());
        (g.len(), g.iter().map(|(_, f)| f.heap_bytes()).sum())
    }
}

impl Workspace {
    fn prepare(
        terrain: Terrain,
        valley: &ValleyParams,
        masking_bytes: usize,
        progress: &mut dyn Progress,
    ) -> Result<Self, String> {
        let t = Instant::now();
        let valleys = valley::detect(&terrain, valley, progress)
            .map_err(|e| format!("detecting valleys: {e}"))?;
        Ok(Self {
            terrain,
            valleys,
            build_s: t.elapsed().as_secs_f64(),
            heuristics: Default::default(),
            masking: MaskingCache::new(masking_bytes),
        })
    }

    /// The masking fields of `threats` on this workspace's terrain, in their order, under
    /// their names and weights, and how many had to be computed (the others were kept from
    /// earlier plans). Fields are computed on the workspace's own terrain (no-fly areas do not
    /// hide anything) with the default sweep parameters.
    pub(crate) fn masking(
        &self,
        threats: &[Threat],
        progress: &mut dyn Progress,
    ) -> Result<(Masking, usize), VisibilityError> {
        let mut fields: Vec<Option<MaskingField>> = Vec::with_capacity(threats.len());
        let mut missing = Vec::new();
        for (i, t) in threats.iter().enumerate() {
            match self.masking.get(&threat_key(t)) {
                Some(f) => fields.push(Some((*f).clone().relabelled(&t.name, t.weight))),
                None => {
                    fields.push(None);
                    missing.push(i);
                }
            }
        }
        // One computation per distinct missing threat (a request may repeat one).
        let mut distinct: Vec<usize> = Vec::new();
        for &i in &missing {
            if !distinct
                .iter()
                .any(|&j| threat_key(&threats[j]) == threat_key(&threats[i]))
            {
                distinct.push(i);
            }
        }
        if !distinct.is_empty() {
            let sites = distinct
                .iter()
                .map(|&i| threats[i].site(&self.terrain))
                .collect::<Result<Vec<_>, _>>()?;
            let computed =
                Masking::compute(&self.terrain, &sites, &SweepParams::default(), progress)?;
            for (&i, f) in distinct.iter().zip(computed.fields()) {
                self.masking
                    .put(threat_key(&threats[i]), Arc::new(f.clone()));
            }
            for &i in &missing {
                let k = threat_key(&threats[i]);
                let at = distinct
                    .iter()
                    .position(|&j| threat_key(&threats[j]) == k)
                    .expect("every missing threat has a computed field");
                let t = &threats[i];
                fields[i] = Some(computed.fields()[at].clone().relabelled(&t.name, t.weight));
            }
        }
        let fields = fields.into_iter().map(|f| f.expect("filled")).collect();
        Ok((Masking::from_fields(fields)?, distinct.len()))
    }

    /// Masking fields kept on this workspace and their bytes.
    pub(crate) fn masking_stats(&self) -> (usize, usize) {
        self.masking.stats()
    }
}

/// A latitude/longitude box (degrees).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct LatLonBox {
    pub(crate) south: f64,
    pub(crate) west: f64,
    pub(crate) north: f64,
    pub(crate) east: f64,
}

impl LatLonBox {
    pub(crate) fn intersects(&self, o: &LatLonBox) -> bool {
        self.south <= o.north && o.south <= self.north && self.west <= o.east && o.west <= self.east
    }

    /// True when `(lat, lon)` lies in the box (edges included).
    pub(crate) fn contains(&self, lat: f64, lon: f64) -> bool {
        lat >= self.south && lat <= self.north && lon >= self.west && lon <= self.east
    }
}

/// A loaded source.
pub(crate) struct Source {
    pub(crate) name: String,
    pub(crate) kind: &'static str,
    /// The source, kept for cropped workspaces (`None` when the base is complete); windows of
    /// it are read on demand.
    raster: Option<DemSource>,
    /// The base workspace (whole source).
    pub(crate) base: Arc<Workspace>,
    /// True when the base is at native resolution (plans use it directly).
    pub(crate) base_is_native: bool,
    /// Native cell size (m).
    pub(crate) native_cell_m: f64,
    /// Shaded relief of the base (tint × shading), for `relief` tiles.
    pub(crate) relief: Grid<[u8; 3]>,
    /// Grey hillshade of the base, for `hillshade` tiles.
    pub(crate) shade: Grid<[u8; 3]>,
    /// Outline of the base in lat/lon.
    pub(crate) bounds: LatLonBox,
    /// A start and goal along the valleys (`[lat, lon]`), as the demo picks them.
    pub(crate) suggested: Option<[[f64; 2]; 2]>,
}

impl Source {
    /// Workspace `(x, y)` of a lat/lon in the base, when inside its extent.
    pub(crate) fn locate(&self, lat: f64, lon: f64) -> Option<(f64, f64)> {
        let t = &self.base.terrain;
        let (x, y) = t.from_latlon(lat, lon).ok()?;
        t.contains(x, y).then_some((x, y))
    }
}

/// Every source plus the LRU of cropped workspaces.
pub(crate) struct Sources {
    pub(crate) list: Vec<Source>,
    cache: Mutex<Vec<(usize, Arc<Workspace>)>>,
    capacity: usize,
    max_cells: usize,
    pub(crate) builds: std::sync::atomic::AtomicUsize,
    /// The valley detector of every workspace.
    valley: ValleyParams,
    /// Bytes of masking fields each workspace keeps.
    masking_bytes: usize,
}

fn outline_bounds(t: &Terrain) -> Result<LatLonBox, String> {
    let (w, h) = t.extent();
    let n = 32;
    let mut b = LatLonBox {
        south: f64::INFINITY,
        west: f64::INFINITY,
        north: f64::NEG_INFINITY,
        east: f64::NEG_INFINITY,
    };
    for i in 0..=n {
        let f = i as f64 / n as f64;
        for (x, y) in [(f * w, 0.0), (f * w, h), (0.0, f * h), (w, f * h)] {
            let (lat, lon) = t.to_latlon(x, y).map_err(|e| e.to_string())?;
            b.south = b.south.min(lat);
            b.north = b.north.max(lat);
            b.west = b.west.min(lon);
            b.east = b.east.max(lon);
        }
    }
    Ok(b)
}

impl Sources {
    pub(crate) fn load(
        specs: &[SourceSpec],
        limits: &Limits,
        valley: &ValleyParams,
        progress: &mut dyn Progress,
    ) -> Result<Self, ServeError> {
        let demo = [SourceSpec::demo()];
        let specs = if specs.is_empty() { &demo[..] } else { specs };
        let mut list = Vec::with_capacity(specs.len());
        for spec in specs {
            let err = |message: String| ServeError::Source {
                name: spec.label(),
                message,
            };
            list.push(load_one(spec, limits, valley, progress).map_err(err)?);
        }
        Ok(Self {
            list,
            cache: Mutex::new(Vec::new()),
            capacity: limits.workspace_cache,
            max_cells: limits.max_workspace_cells,
            builds: Default::default(),
            valley: *valley,
            masking_bytes: limits.masking_cache_bytes,
        })
    }

    /// One line per source for the start-up message.
    pub(crate) fn describe(&self) -> Vec<String> {
        self.list
            .iter()
            .map(|s| {
                let t = &s.base.terrain;
                let warning = if s.base.valleys.is_empty() {
                    format!(
                        "; warning: the {} detector found no valleys here, so plans ignore \
                         valleys (valley deviation is infinite); restart with another detector \
                         (--valleys flow or combined) or its parameters (e.g. a smaller \
                         --min-curvature or --min-area-km2)",
                        s.base.valleys.method
                    )
                } else {
                    String::new()
                };
                format!(
                    "{}: {} x {} cells of {:.0} m{}, {} valley points, lat {:.4}..{:.4}, lon {:.4}..{:.4}{warning}",
                    s.name,
                    t.width(),
                    t.height(),
                    t.cell_size(),
                    if s.base_is_native { "" } else { " (overview)" },
                    s.base.valleys.len(),
                    s.bounds.south,
                    s.bounds.north,
                    s.bounds.west,
                    s.bounds.east
                )
            })
            .collect()
    }

    /// Masking fields kept over every workspace (bases and cropped ones) and their bytes.
    pub(crate) fn masking_stats(&self) -> (usize, usize) {
        let mut out = (0, 0);
        let mut add = |w: &Workspace| {
            let (n, b) = w.masking_stats();
            out.0 += n;
            out.1 += b;
        };
        for s in &self.list {
            add(&s.base);
        }
        if let Ok(c) = self.cache.lock() {
            for (_, w) in c.iter() {
                add(w);
            }
        }
        out
    }

    /// Cropped workspaces held in the LRU.
    pub(crate) fn cached(&self) -> usize {
        self.cache.lock().map(|c| c.len()).unwrap_or(0)
    }

    /// The first source whose base contains every point, with the points' workspace coordinates.
    pub(crate) fn find(&self, pts: &[(f64, f64)]) -> Option<usize> {
        self.list
            .iter()
            .position(|s| pts.iter().all(|&(lat, lon)| s.locate(lat, lon).is_some()))
    }

    /// The workspace to plan `pts` (lat/lon) on in source `src`, and whether it was ready.
    /// Builds (and caches) a cropped workspace for sources too large for one.
    pub(crate) fn workspace_for(
        &self,
        src: usize,
        pts: &[(f64, f64)],
        progress: &mut dyn Progress,
    ) -> Result<(Arc<Workspace>, bool), String> {
        let source = &self.list[src];
        if source.base_is_native {
            return Ok((source.base.clone(), true));
        }
        let margin_m = 2_000.0_f64;
        let inside = |w: &Workspace| {
            pts.iter()
                .all(|&(lat, lon)| match w.terrain.from_latlon(lat, lon) {
                    Ok((x, y)) => {
                        let (ew, eh) = w.terrain.extent();
                        x >= margin_m.min(ew / 4.0)
                            && y >= margin_m.min(eh / 4.0)
                            && x <= ew - margin_m.min(ew / 4.0)
                            && y <= eh - margin_m.min(eh / 4.0)
                    }
                    Err(_) => false,
                })
        };
        if let Ok(mut cache) = self.cache.lock()
            && let Some(i) = cache.iter().position(|(s, w)| *s == src && inside(w))
        {
            let entry = cache.remove(i);
            let ws = entry.1.clone();
            cache.insert(0, entry);
            return Ok((ws, true));
        }
        let crop = crop_around(pts, source.native_cell_m);
        let (lat_span_m, lon_span_m) = match crop {
            Crop::BBox {
                south,
                west,
                north,
                east,
            } => {
                let clat = (0.5 * (south + north)).to_radians().cos().max(0.01);
                (
                    (north - south) * 111_320.0,
                    (east - west) * 111_320.0 * clat,
                )
            }
            Crop::Center { radius_m, .. } => (2.0 * radius_m, 2.0 * radius_m),
        };
        let cells = (lat_span_m / source.native_cell_m) * (lon_span_m / source.native_cell_m);
        if cells > self.max_cells as f64 {
            return Err(format!(
                "the route area ({:.0} km x {:.0} km, about {:.0} cells of {:.0} m) exceeds the server's workspace limit of {} cells",
                lon_span_m / 1e3,
                lat_span_m / 1e3,
                cells,
                source.native_cell_m,
                self.max_cells
            ));
        }
        let raster = source
            .raster
            .as_ref()
            .ok_or_else(|| "this source cannot be cropped".to_string())?;
        let params = TerrainParams {
            crop: Some(crop),
            ..TerrainParams::default()
        };
        // The grid from the headers first: refuse before reading a sample.
        let frame = raster
            .frame(&params)
            .map_err(|e| format!("building the workspace: {e}"))?;
        if frame.width * frame.height > self.max_cells {
            return Err(format!(
                "the route area needs {} x {} cells, over the server's workspace limit of {} cells",
                frame.width, frame.height, self.max_cells
            ));
        }
        // Only the part of the source the crop needs is read (for a GeoTIFF or a COG, only
        // the strips or tiles it meets).
        let terrain = raster
            .terrain_window(&params, frame.full(), progress)
            .map_err(|e| format!("building the workspace: {e}"))?;
        let ws = Arc::new(Workspace::prepare(
            terrain,
            &self.valley,
            self.masking_bytes,
            progress,
        )?);
        self.builds
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        if self.capacity > 0
            && let Ok(mut cache) = self.cache.lock()
        {
            cache.insert(0, (src, ws.clone()));
            cache.truncate(self.capacity);
        }
        Ok((ws, false))
    }
}

/// A lat/lon box around `pts` with a margin of a quarter of the span (at least 5 km), snapped
/// outwards to 0.05° so nearby requests share workspaces.
fn crop_around(pts: &[(f64, f64)], cell_m: f64) -> Crop {
    let (mut s, mut w, mut n, mut e) = (90.0_f64, 180.0_f64, -90.0_f64, -180.0_f64);
    for &(lat, lon) in pts {
        s = s.min(lat);
        n = n.max(lat);
        w = w.min(lon);
        e = e.max(lon);
    }
    let clat = (0.5 * (s + n)).to_radians().cos().max(0.01);
    let span_m = ((n - s) * 111_320.0).max((e - w) * 111_320.0 * clat);
    let margin_m = (0.25 * span_m).max(5_000.0).max(50.0 * cell_m);
    let dlat = margin_m / 111_320.0;
    let dlon = margin_m / (111_320.0 * clat);
    let snap_down = |v: f64| (v / 0.05).floor() * 0.05;
    let snap_up = |v: f64| (v / 0.05).ceil() * 0.05;
    Crop::BBox {
        south: snap_down(s - dlat).max(-89.9),
        west: snap_down(w - dlon).max(-180.0),
        north: snap_up(n + dlat).min(89.9),
        east: snap_up(e + dlon).min(180.0),
    }
}

/// What [`load_source`] makes: name, kind, the source when the base is an overview, the base
/// terrain, the native cell size and whether the base is native.
type Loaded = (String, &'static str, Option<DemSource>, Terrain, f64, bool);

/// Opens `inputs` as one [`DemSource`] and builds its base: the whole source at its native
/// cell size when that workspace fits the cell limit, else a coarser overview (the source is
/// then kept for cropped workspaces, read window by window).
fn load_source(
    inputs: &[PathBuf],
    crs: Option<&str>,
    remote: &SourceOptions,
    limits: &Limits,
    progress: &mut dyn Progress,
) -> Result<Loaded, String> {
    let crs = crs
        .map(Crs::parse)
        .transpose()
        .map_err(|e| format!("--crs: {e}"))?;
    let source = DemSource::open_with(
        inputs,
        &OpenOptions {
            crs,
            ..Default::default()
        },
        remote,
    )
    .map_err(|e| e.to_string())?;
    let name = name_of(inputs);
    let frame = source
        .frame(&TerrainParams::default())
        .map_err(|e| e.to_string())?;
    let native = frame.cell_size;
    let cells = frame.width * frame.height;
    // The native workspace when it fits, else an overview of about the limit's cells.
    let (params, is_native) = if cells <= limits.max_workspace_cells {
        (TerrainParams::default(), true)
    } else {
        let f = (cells as f64 / limits.max_workspace_cells as f64).sqrt() * 1.05;
        (
            TerrainParams {
                cell_size_m: Some((native * f).ceil()),
                ..TerrainParams::default()
            },
            false,
        )
    };
    let mut t = source
        .terrain(&params, progress)
        .map_err(|e| e.to_string())?;
    if t.width() * t.height() > limits.max_workspace_cells {
        return Err(format!(
            "its workspace of {} x {} cells exceeds the limit of {} cells",
            t.width(),
            t.height(),
            limits.max_workspace_cells
        ));
    }
    t.name = name.clone();
    let keep = (!is_native).then_some(source);
    Ok((name, kind_of(inputs), keep, t, native, is_native))
}

fn load_one(
    spec: &SourceSpec,
    limits: &Limits,
    valley: &ValleyParams,
    progress: &mut dyn Progress,
) -> Result<Source, String> {
    let (name, kind, raster, terrain, native, base_is_native) = match spec {
        SourceSpec::Demo { seed } => {
            let params = SyntheticParams {
                seed: *seed,
                ..SyntheticParams::default()
            };
            let t = synthetic::generate(&params).map_err(|e| e.to_string())?;
            let cs = t.cell_size();
            ("demo".to_string(), "demo", None, t, cs, true)
        }
        SourceSpec::File { path, crs } => load_source(
            std::slice::from_ref(path),
            crs.as_deref(),
            &SourceOptions::default(),
            limits,
            progress,
        )?,
        SourceSpec::Inputs {
            inputs,
            crs,
            remote,
        } => load_source(inputs, crs.as_deref(), remote, limits, progress)?,
    };
    let bounds = outline_bounds(&terrain)?;
    let relief = hillshade::shaded_relief(&terrain, 1.5);
    let shade = hillshade::hillshade(&terrain, 315.0, 45.0, 1.5).map(|&v| {
        let g = if v.is_nan() {
            0
        } else {
            (40.0 + 215.0 * v).round() as u8
        };
        [g, g, g]
    });
    let base = Workspace::prepare(terrain, valley, limits.masking_cache_bytes, progress)?;
    let suggested = crate::experiment::demo::pick_start_goal(&base.terrain, &base.valleys)
        .and_then(|(a, b)| {
            let a = base.terrain.to_latlon(a.0, a.1).ok()?;
            let b = base.terrain.to_latlon(b.0, b.1).ok()?;
            Some([[a.0, a.1], [b.0, b.1]])
        });
    Ok(Source {
        name,
        kind,
        raster,
        base: Arc::new(base),
        base_is_native,
        native_cell_m: native,
        relief,
        shade,
        bounds,
        suggested,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn masking_fields_are_kept_by_geometry_and_bounded_by_bytes() {
        let terrain = Terrain::from_fn(60, 60, 30.0, "bumps", |x, y| {
            200.0 + 40.0 * (x / 190.0).sin() * (y / 230.0).cos()
        })
        .unwrap();
        let ll = |x: f64, y: f64| terrain.to_latlon(x, y).unwrap();
        let ws = Workspace::prepare(
            terrain.clone(),
            &ValleyParams::default(),
            1 << 30,
            &mut crate::progress::NoProgress,
        )
        .unwrap();
        let (a, b) = (ll(500.0, 600.0), ll(1300.0, 1100.0));
        let mut t1 = Threat::new("T1", a.0, a.1);
        t1.range_m = 800.0;
        let mut t2 = Threat::new("T2", b.0, b.1);
        t2.range_m = 800.0;
        let np = &mut crate::progress::NoProgress;
        let (m, computed) = ws.masking(&[t1.clone(), t2.clone()], np).unwrap();
        assert_eq!((m.len(), computed), (2, 2));
        // Renamed and re-weighted, in another order, once repeated: nothing computed.
        let mut t1b = t1.clone();
        t1b.name = "radar".into();
        t1b.weight = 4.0;
        let (m2, computed) = ws.masking(&[t2.clone(), t1b.clone(), t1b], np).unwrap();
        assert_eq!((m2.len(), computed), (3, 0));
        assert_eq!(m2.fields()[1].site().name, "radar");
        assert_eq!(m2.fields()[1].site().weight, 4.0);
        assert_eq!(m2.fields()[1].to_grid(), m.fields()[0].to_grid());
        assert_eq!(ws.masking_stats().0, 2);
        // Another height is another field.
        let mut t3 = t1.clone();
        t3.height_agl_m = 25.0;
        assert_eq!(ws.masking(&[t3], np).unwrap().1, 1);
        assert_eq!(ws.masking_stats().0, 3);
        // A budget for one field: the most recent is kept.
        let small = Workspace::prepare(
            terrain,
            &ValleyParams::default(),
            m.fields()[0].heap_bytes().max(m.fields()[1].heap_bytes()) + 16,
            &mut crate::progress::NoProgress,
        )
        .unwrap();
        small.masking(&[t1.clone()], np).unwrap();
        small.masking(&[t2.clone()], np).unwrap();
        assert!(small.masking_stats().0 <= 1);
        assert_eq!(small.masking(&[t2], np).unwrap().1, 0);
        // A threat off the workspace is an error naming it.
        let off = Threat::new("far", a.0 + 1.0, a.1);
        let e = small.masking(&[off], np).unwrap_err().to_string();
        assert!(e.contains("far") && e.contains("off the map"), "{e}");
    }

    #[test]
    fn crops_snap_and_keep_a_margin() {
        let Crop::BBox {
            south,
            west,
            north,
            east,
        } = crop_around(&[(-32.6, -69.8), (-32.4, -69.5)], 90.0)
        else {
            panic!("bbox expected")
        };
        assert!(
            south < -32.6 - 0.04 && north > -32.4 + 0.04,
            "{south} {north}"
        );
        assert!(west < -69.8 - 0.05 && east > -69.5 + 0.05, "{west} {east}");
        for v in [south, west, north, east] {
            assert!(((v / 0.05).round() * 0.05 - v).abs() < 1e-9, "{v}");
        }
    }

    #[test]
    fn a_source_without_valleys_is_described_with_a_warning_and_the_remedy() {
        let mut valley = ValleyParams {
            method: crate::valley::Method::Curvature,
            ..ValleyParams::default()
        };
        valley.curvature.min_curvature_per_m = 1.0;
        let sources = Sources::load(
            &[SourceSpec::demo()],
            &Limits::default(),
            &valley,
            &mut crate::progress::NoProgress,
        )
        .unwrap();
        let d = sources.describe();
        assert!(
            d[0].contains("0 valley points")
                && d[0].contains("warning")
                && d[0].contains("--valleys"),
            "{d:?}"
        );
        // The default detector finds valleys on the demo terrain: no warning.
        let sources = Sources::load(
            &[SourceSpec::demo()],
            &Limits::default(),
            &ValleyParams::default(),
            &mut crate::progress::NoProgress,
        )
        .unwrap();
        let d = sources.describe();
        assert!(!d[0].contains("warning"), "{d:?}");
    }
}
