//! No-fly airspace: zones from GeoJSON Polygons/MultiPolygons, closed conservatively for the
//! planners and checked exactly by the flyability checker.
//!
//! A zone has an optional floor and ceiling (properties `floor_m`, `ceiling_m`), each metres
//! above mean sea level or above ground (property `reference`: `"MSL"` (default) or `"AGL"`;
//! `floor_reference`/`ceiling_reference` set them separately). Without a floor the zone is
//! closed from the ground up; without a ceiling, up to any altitude.
//!
//! - **Planners, zones closed from the ground with no ceiling** ([`close_zones`]): every cell of
//!   the workspace that a zone's polygon touches (the cell's square and the polygon intersect)
//!   becomes a no-fly cell (`NaN`), which every planner already avoids: the bilinear terrain is
//!   undefined next to such a cell, so no point of the polygon can be flown through.
//! - **Planners, zones with a floor and/or a ceiling** ([`Bands`]): their cells stay open and
//!   carry a conservative forbidden altitude band, which the shared clearance checks
//!   ([`crate::plan::collision::Clearance::check_band`]) refuse with the safety margin below a
//!   floor and above a ceiling: Hybrid A* flies under and over such zones; the 2D baselines
//!   close their columns and route around them ([`crate::plan::with_band_columns_closed`];
//!   docs/MISSIONS.md).
//! - **Checker** ([`Zones::first_entry`], run by [`crate::metrics::check_flyability`] through
//!   [`crate::terrain::Terrain::airspace`]): independently of the raster, every chord between
//!   consecutive route samples is tested against the zones' polygons exactly (its ends by
//!   point-in-polygon, its crossings of the zone boundaries by segment intersection), with the
//!   altitude along the chord against the floor and ceiling.
//!
//! Polygon edges are straight lines in the workspace projection (vertices are projected, edges
//! are not densified); both the raster and the checker use the same projected polygons.
//!
//! Units: metres (workspace frame, altitudes MSL); input coordinates WGS 84 degrees.

use serde::Serialize;
use serde_json::Value;

use crate::terrain::Terrain;

/// Most zones accepted from one set of inputs.
pub const MAX_ZONES: usize = 10_000;
/// Most polygon vertices accepted over all zones.
pub const MAX_VERTICES: usize = 1_000_000;

/// What a floor or ceiling altitude is measured from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "UPPERCASE")]
pub enum Reference {
    /// Above mean sea level.
    Msl,
    /// Above the ground (terrain) under the point.
    Agl,
}

/// A floor or ceiling of a zone.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Limit {
    /// Altitude (m) above the reference.
    pub m: f64,
    /// The reference.
    pub reference: Reference,
}

impl Limit {
    /// The limit's altitude MSL over ground `ground` (m MSL).
    pub fn msl(&self, ground: f64) -> f64 {
        match self.reference {
            Reference::Msl => self.m,
            Reference::Agl => ground + self.m,
        }
    }
}

/// Polygons, each an outer ring followed by holes, each ring a list of 2D points.
pub type Polygons = Vec<Vec<Vec<(f64, f64)>>>;

/// One no-fly zone in geographic coordinates.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Zone {
    /// Its name (property `name`, or `"<source> #<n>"`).
    pub name: String,
    /// Polygons, each an outer ring followed by holes; rings are `(lat, lon)` degrees.
    pub polygons: Vec<Vec<Vec<(f64, f64)>>>,
    /// Floor; `None` = from the ground.
    pub floor: Option<Limit>,
    /// Ceiling; `None` = no upper limit.
    pub ceiling: Option<Limit>,
}

/// Bad airspace input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct AirspaceError(pub String);

fn err(msg: impl Into<String>) -> AirspaceError {
    AirspaceError(msg.into())
}

/// Parses GeoJSON text (a FeatureCollection, a Feature, or a bare Polygon/MultiPolygon) into
/// zones; `source` names the input in messages and default zone names. Features whose geometry
/// is not a polygon are refused.
pub fn parse_geojson(text: &str, source: &str) -> Result<Vec<Zone>, AirspaceError> {
    let v: Value =
        serde_json::from_str(text).map_err(|e| err(format!("{source}: not GeoJSON: {e}")))?;
    zones_from_value(&v, source)
}

/// Like [`parse_geojson`] from a parsed JSON value (e.g. a Python `__geo_interface__`).
pub fn zones_from_value(v: &Value, source: &str) -> Result<Vec<Zone>, AirspaceError> {
    let mut out = Vec::new();
    let mut vertices = 0usize;
    match v.get("type").and_then(Value::as_str) {
        Some("FeatureCollection") => {
            let feats = v
                .get("features")
                .and_then(Value::as_array)
                .ok_or_else(|| err(format!("{source}: a FeatureCollection needs \"features\"")))?;
            if feats.len() > MAX_ZONES {
                return Err(err(format!(
                    "{source}: {} features (at most {MAX_ZONES} zones)",
                    feats.len()
                )));
            }
            for (i, f) in feats.iter().enumerate() {
                out.push(feature(f, source, i, &mut vertices)?);
            }
        }
        Some("Feature") => out.push(feature(v, source, 0, &mut vertices)?),
        Some("Polygon" | "MultiPolygon") => out.push(Zone {
            name: format!("{source} #1"),
            polygons: geometry(v, &format!("{source} #1"), &mut vertices)?,
            floor: None,
            ceiling: None,
        }),
        Some(t) => {
            return Err(err(format!(
                "{source}: GeoJSON type {t} is not a no-fly zone (expected a FeatureCollection, \
                 Feature, Polygon or MultiPolygon)"
            )));
        }
        None => return Err(err(format!("{source}: GeoJSON object without \"type\""))),
    }
    Ok(out)
}

fn feature(f: &Value, source: &str, i: usize, vertices: &mut usize) -> Result<Zone, AirspaceError> {
    let props = f.get("properties").filter(|p| p.is_object());
    let prop = |k: &str| props.and_then(|p| p.get(k)).filter(|v| !v.is_null());
    let name = match prop("name") {
        Some(Value::String(s)) => s.replace(['\n', '\r'], " "),
        Some(other) => other.to_string(),
        None => format!("{source} #{}", i + 1),
    };
    let geom = f
        .get("geometry")
        .filter(|g| !g.is_null())
        .ok_or_else(|| err(format!("zone '{name}': the feature has no geometry")))?;
    let polygons = geometry(geom, &name, vertices)?;
    let reference = |k: &str| -> Result<Option<Reference>, AirspaceError> {
        match prop(k) {
            None => Ok(None),
            Some(Value::String(s)) => match s.to_ascii_uppercase().as_str() {
                "MSL" | "AMSL" => Ok(Some(Reference::Msl)),
                "AGL" | "SFC" => Ok(Some(Reference::Agl)),
                _ => Err(err(format!(
                    "zone '{name}': {k} must be \"MSL\" or \"AGL\", got '{s}'"
                ))),
            },
            Some(v) => Err(err(format!(
                "zone '{name}': {k} must be \"MSL\" or \"AGL\", got {v}"
            ))),
        }
    };
    let common = reference("reference")?.unwrap_or(Reference::Msl);
    let limit = |k: &str, rk: &str| -> Result<Option<Limit>, AirspaceError> {
        let Some(v) = prop(k) else { return Ok(None) };
        let m = v
            .as_f64()
            .filter(|m| m.is_finite() && m.abs() < 1e5)
            .ok_or_else(|| {
                err(format!(
                    "zone '{name}': {k} must be a number of metres within ±100 km, got {v}"
                ))
            })?;
        Ok(Some(Limit {
            m,
            reference: reference(rk)?.unwrap_or(common),
        }))
    };
    let floor = limit("floor_m", "floor_reference")?;
    let ceiling = limit("ceiling_m", "ceiling_reference")?;
    if let (Some(f), Some(c)) = (floor, ceiling) {
        if f.reference == c.reference && f.m >= c.m {
            return Err(err(format!(
                "zone '{name}': floor_m {} must be below ceiling_m {}",
                f.m, c.m
            )));
        }
    }
    Ok(Zone {
        name,
        polygons,
        floor,
        ceiling,
    })
}

fn geometry(g: &Value, name: &str, vertices: &mut usize) -> Result<Polygons, AirspaceError> {
    let coords = g
        .get("coordinates")
        .and_then(Value::as_array)
        .ok_or_else(|| err(format!("zone '{name}': the geometry has no coordinates")))?;
    match g.get("type").and_then(Value::as_str) {
        Some("Polygon") => Ok(vec![polygon(coords, name, vertices)?]),
        Some("MultiPolygon") => coords
            .iter()
            .map(|p| {
                let p = p
                    .as_array()
                    .ok_or_else(|| err(format!("zone '{name}': a polygon must be an array")))?;
                polygon(p, name, vertices)
            })
            .collect(),
        Some(t) => Err(err(format!(
            "zone '{name}': geometry {t} is not a Polygon or MultiPolygon"
        ))),
        None => Err(err(format!("zone '{name}': geometry without \"type\""))),
    }
}

fn polygon(
    rings: &[Value],
    name: &str,
    vertices: &mut usize,
) -> Result<Vec<Vec<(f64, f64)>>, AirspaceError> {
    if rings.is_empty() {
        return Err(err(format!("zone '{name}': a polygon needs an outer ring")));
    }
    let mut out = Vec::with_capacity(rings.len().min(1024));
    for r in rings {
        let pts = r.as_array().ok_or_else(|| {
            err(format!(
                "zone '{name}': a ring must be an array of positions"
            ))
        })?;
        *vertices += pts.len();
        if *vertices > MAX_VERTICES {
            return Err(err(format!(
                "zone '{name}': more than {MAX_VERTICES} polygon vertices in all"
            )));
        }
        let mut ring = Vec::with_capacity(pts.len());
        for p in pts {
            let (lon, lat) = match p.as_array().map(Vec::as_slice) {
                Some([lon, lat, ..]) => (lon.as_f64(), lat.as_f64()),
                _ => (None, None),
            };
            let (Some(lon), Some(lat)) = (lon, lat) else {
                return Err(err(format!(
                    "zone '{name}': a position must be [longitude, latitude], got {p}"
                )));
            };
            if !((-90.0..=90.0).contains(&lat) && (-180.0..=180.0).contains(&lon)) {
                return Err(err(format!(
                    "zone '{name}': position [{lon}, {lat}] is not a longitude, latitude pair \
                     (GeoJSON order is [lon, lat])"
                )));
            }
            ring.push((lat, lon));
        }
        if ring.len() > 1 && ring.first() == ring.last() {
            ring.pop();
        }
        ring.dedup();
        if ring.len() < 3 {
            return Err(err(format!(
                "zone '{name}': a ring needs at least 3 distinct positions"
            )));
        }
        out.push(ring);
    }
    Ok(out)
}

/// One zone on a workspace: its polygons in workspace metres.
#[derive(Debug, Clone, PartialEq)]
pub struct ZoneXY {
    /// The zone's name.
    pub name: String,
    /// Polygons (outer ring, then holes), vertices `(x, y)` in workspace metres.
    pub polygons: Vec<Vec<Vec<(f64, f64)>>>,
    /// Floor; `None` = from the ground.
    pub floor: Option<Limit>,
    /// Ceiling; `None` = no upper limit.
    pub ceiling: Option<Limit>,
    /// Bounding box `(x0, y0, x1, y1)`.
    bbox: (f64, f64, f64, f64),
}

/// Where a route enters a zone.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Entry {
    /// The zone's name.
    pub zone: String,
    /// Index of the route sample that starts the chord entering it.
    pub sample: usize,
    /// The point `(x, y, z)` inside (workspace metres, MSL).
    pub point: [f64; 3],
}

/// Zones projected onto one workspace, for the exact checks.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Zones {
    /// The zones.
    pub zones: Vec<ZoneXY>,
}

impl Zones {
    /// Projects `zones` onto `terrain`'s workspace.
    pub fn project(terrain: &Terrain, zones: &[Zone]) -> Result<Self, AirspaceError> {
        let mut out = Vec::with_capacity(zones.len());
        for z in zones {
            let mut polys = Vec::with_capacity(z.polygons.len());
            let mut bbox = (
                f64::INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::NEG_INFINITY,
            );
            for p in &z.polygons {
                let mut rings = Vec::with_capacity(p.len());
                for r in p {
                    let mut ring = Vec::with_capacity(r.len());
                    for &(lat, lon) in r {
                        let (x, y) = terrain
                            .from_latlon(lat, lon)
                            .map_err(|e| err(format!("zone '{}': {e}", z.name)))?;
                        if !(x.is_finite() && y.is_finite()) {
                            return Err(err(format!(
                                "zone '{}': ({lat}, {lon}) cannot be projected onto the workspace",
                                z.name
                            )));
                        }
                        bbox = (bbox.0.min(x), bbox.1.min(y), bbox.2.max(x), bbox.3.max(y));
                        ring.push((x, y));
                    }
                    rings.push(ring);
                }
                polys.push(rings);
            }
            out.push(ZoneXY {
                name: z.name.clone(),
                polygons: polys,
                floor: z.floor,
                ceiling: z.ceiling,
                bbox,
            });
        }
        Ok(Self { zones: out })
    }

    /// True when there are no zones.
    pub fn is_empty(&self) -> bool {
        self.zones.is_empty()
    }

    /// The first zone whose polygon contains `(x, y)` (horizontally; boundary included).
    pub fn containing(&self, x: f64, y: f64) -> Option<&ZoneXY> {
        self.zones.iter().find(|z| z.contains(x, y))
    }

    /// The first place where the route through `points` (`(x, y, z)`, straight chords between
    /// them) is inside a zone, both horizontally and between its floor and ceiling; `ground`
    /// gives the terrain elevation for AGL limits (`None` off the terrain: then an AGL limit
    /// is taken as met, i.e. the point counts as inside).
    pub fn first_entry(
        &self,
        points: &[[f64; 3]],
        ground: &dyn Fn(f64, f64) -> Option<f64>,
    ) -> Option<Entry> {
        let hit = |z: &ZoneXY, k: usize, p: [f64; 3]| -> Option<Entry> {
            z.in_band(p[2], ground(p[0], p[1])).then(|| Entry {
                zone: z.name.clone(),
                sample: k,
                point: p,
            })
        };
        for (k, p) in points.iter().enumerate() {
            for z in &self.zones {
                if z.contains(p[0], p[1]) {
                    if let Some(e) = hit(z, k, *p) {
                        return Some(e);
                    }
                }
            }
            let Some(q) = points.get(k + 1) else { break };
            for z in &self.zones {
                let (x0, y0, x1, y1) = z.bbox;
                if p[0].max(q[0]) < x0 || p[0].min(q[0]) > x1 || p[1].max(q[1]) < y0 {
                    continue;
                }
                if p[1].min(q[1]) > y1 {
                    continue;
                }
                // Where the chord crosses the zone's boundary it is on the zone (a touch counts).
                for ring in z.polygons.iter().flatten() {
                    for i in 0..ring.len() {
                        let (a, b) = (ring[i], ring[(i + 1) % ring.len()]);
                        if let Some(t) = crossing((p[0], p[1]), (q[0], q[1]), a, b) {
                            let at = [
                                p[0] + t * (q[0] - p[0]),
                                p[1] + t * (q[1] - p[1]),
                                p[2] + t * (q[2] - p[2]),
                            ];
                            if let Some(e) = hit(z, k, at) {
                                return Some(e);
                            }
                        }
                    }
                }
            }
        }
        None
    }
}

impl ZoneXY {
    /// True when `(x, y)` is inside one of the zone's polygons (inside the outer ring and not
    /// strictly inside a hole; even-odd over the rings).
    pub fn contains(&self, x: f64, y: f64) -> bool {
        let (x0, y0, x1, y1) = self.bbox;
        if x < x0 || x > x1 || y < y0 || y > y1 {
            return false;
        }
        self.polygons.iter().any(|p| {
            p.iter().filter(|r| in_ring(r, x, y)).count() % 2 == 1
                || p.iter().any(|r| on_ring(r, x, y))
        })
    }

    /// True when altitude `z` (m MSL) is between the floor and the ceiling over ground
    /// `ground` (`None`: unknown ground, AGL limits are taken as met).
    pub fn in_band(&self, z: f64, ground: Option<f64>) -> bool {
        let above_floor = match (self.floor, ground) {
            (None, _) => true,
            (Some(f), Some(g)) => z >= f.msl(g),
            (Some(f), None) => f.reference == Reference::Agl || z >= f.m,
        };
        let below_ceiling = match (self.ceiling, ground) {
            (None, _) => true,
            (Some(c), Some(g)) => z <= c.msl(g),
            (Some(c), None) => c.reference == Reference::Agl || z <= c.m,
        };
        above_floor && below_ceiling
    }
}

/// Even-odd crossing test of one ring.
fn in_ring(ring: &[(f64, f64)], x: f64, y: f64) -> bool {
    let mut c = false;
    let n = ring.len();
    let mut j = n - 1;
    for i in 0..n {
        let (xi, yi) = ring[i];
        let (xj, yj) = ring[j];
        if (yi > y) != (yj > y) && x < (xj - xi) * (y - yi) / (yj - yi) + xi {
            c = !c;
        }
        j = i;
    }
    c
}

/// True when `(x, y)` lies on an edge of the ring (within a millimetre).
fn on_ring(ring: &[(f64, f64)], x: f64, y: f64) -> bool {
    (0..ring.len()).any(|i| {
        let (a, b) = (ring[i], ring[(i + 1) % ring.len()]);
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let l2 = dx * dx + dy * dy;
        let t = if l2 > 0.0 {
            (((x - a.0) * dx + (y - a.1) * dy) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (a.0 + t * dx - x).hypot(a.1 + t * dy - y) <= 1e-3
    })
}

/// The parameter `t ∈ [0, 1]` along `p → q` where it meets the segment `a → b`, if it does.
fn crossing(p: (f64, f64), q: (f64, f64), a: (f64, f64), b: (f64, f64)) -> Option<f64> {
    let r = (q.0 - p.0, q.1 - p.1);
    let s = (b.0 - a.0, b.1 - a.1);
    let den = r.0 * s.1 - r.1 * s.0;
    let w = (a.0 - p.0, a.1 - p.1);
    if den.abs() < 1e-12 {
        // Parallel: collinear overlap touches the boundary at an end of one segment.
        if (w.0 * r.1 - w.1 * r.0).abs() > 1e-9 * (1.0 + r.0.hypot(r.1) * s.0.hypot(s.1)) {
            return None;
        }
        let rr = r.0 * r.0 + r.1 * r.1;
        if rr == 0.0 {
            return None;
        }
        let ta = (w.0 * r.0 + w.1 * r.1) / rr;
        let tb = ((b.0 - p.0) * r.0 + (b.1 - p.1) * r.1) / rr;
        let (lo, hi) = (ta.min(tb), ta.max(tb));
        return (hi >= 0.0 && lo <= 1.0).then(|| lo.max(0.0));
    }
    let t = (w.0 * s.1 - w.1 * s.0) / den;
    let u = (w.0 * r.1 - w.1 * r.0) / den;
    ((0.0..=1.0).contains(&t) && (0.0..=1.0).contains(&u)).then_some(t)
}

/// Where `route` first enters a no-fly zone of `terrain` ([`Terrain::airspace`]), checked
/// exactly on the polygons (not the raster); AGL floors and ceilings over the source DEM when
/// there is one (the workspace is closed inside the zones), else the workspace.
pub fn route_entry(route: &crate::plan::Route, terrain: &Terrain) -> Option<Entry> {
    let zones = terrain.airspace()?;
    let pts: Vec<[f64; 3]> = route.samples.iter().map(|s| [s.x, s.y, s.z]).collect();
    let source = terrain.source();
    let ground = |x: f64, y: f64| match source {
        Some(s) => s.elevation_at(x, y),
        None => terrain.elevation_at(x, y),
    };
    zones.first_entry(&pts, &ground)
}

/// Forbidden altitude bands of the zones that have a floor or a ceiling (the planners' 3D
/// constraint; zones closed from the ground with no ceiling are `NaN` cells instead, see
/// [`close_zones`]), built by [`Bands::build`] and queried by [`Bands::at`].
///
/// Per cell that a banded zone touches (the same cells [`close_zones`] would close), the band
/// `[lo, hi]` (m MSL) is the hull of the bands of every banded zone touching it: a floor MSL
/// is its altitude, an AGL floor is added to the **lowest** ground over the cell's bilinear
/// neighbourhood (its 3 x 3 cells on the workspace, and the source DEM's samples under that
/// square when there is one), an AGL ceiling to the **highest**; no floor is `-∞`, no ceiling
/// `+∞`; where the source has a nodata sample (the checker then takes AGL limits as met) an
/// AGL limit opens to `∓∞`. A point's band is the hull over the four cells of its bilinear
/// quad (the cells [`Terrain::elevation_at`] reads), stored per quad: every point of a zone
/// lies in a touched cell, which is a corner of the quad of every point within a quarter cell
/// of it, so a chord at most a quarter cell long whose altitude range misses the band at one
/// of its ends misses the zone's exact band everywhere.
#[derive(Debug, Clone, PartialEq)]
pub struct Bands {
    /// First quad column and row of the window kept, and its size in quads.
    c0: usize,
    r0: usize,
    w: usize,
    h: usize,
    /// Workspace width in cells (quad index = row * width + column, as in the elevation grid).
    width: usize,
    /// `(lo, hi)` (m MSL) per quad of the window; empty (`lo > hi`) where no zone applies.
    quad: Vec<(f64, f64)>,
    /// The banded zones themselves (their columns are closed for the 2D planners).
    zones: Zones,
}

impl ZoneXY {
    /// True when the zone is closed from the ground up to any altitude (no floor, no ceiling):
    /// the planners close its cells (`NaN`) instead of keeping a band.
    pub fn is_column(&self) -> bool {
        self.floor.is_none() && self.ceiling.is_none()
    }
}

impl Bands {
    /// The bands of the zones of `zones` that have a floor or a ceiling over `terrain` (see
    /// the type's docs); `None` when no such zone touches the workspace.
    pub fn build(terrain: &Terrain, zones: &Zones) -> Option<Self> {
        let banded: Vec<ZoneXY> = zones
            .zones
            .iter()
            .filter(|z| !z.is_column())
            .cloned()
            .collect();
        if banded.is_empty() {
            return None;
        }
        let (w, h) = (terrain.width(), terrain.height());
        let cs = terrain.cell_size();
        let data = terrain.elevation().data();
        let source = terrain.source();
        let mut mark = vec![false; w * h];
        // Each zone's cells lie in its bounding box (clamped, one cell of slack); the cells'
        // bands are kept over the union of those windows only.
        let col = |x: f64| ((x / cs).floor().clamp(0.0, (w - 1) as f64)) as usize;
        let row = |y: f64| ((h as f64 - y / cs).floor().clamp(0.0, (h - 1) as f64)) as usize;
        let windows: Vec<(usize, usize, usize, usize)> = banded
            .iter()
            .map(|z| {
                let (x0, y0, x1, y1) = z.bbox;
                (
                    col(x0).saturating_sub(1),
                    row(y1).saturating_sub(1),
                    (col(x1) + 1).min(w - 1),
                    (row(y0) + 1).min(h - 1),
                )
            })
            .collect();
        let uc0 = windows.iter().map(|b| b.0).min().unwrap_or(0);
        let ur0 = windows.iter().map(|b| b.1).min().unwrap_or(0);
        let uw = windows.iter().map(|b| b.2).max().unwrap_or(0) + 1 - uc0;
        let uh = windows.iter().map(|b| b.3).max().unwrap_or(0) + 1 - ur0;
        let empty = (f64::INFINITY, f64::NEG_INFINITY);
        let mut cells: Vec<(f64, f64)> = vec![empty; uw * uh];
        let (mut cmin, mut rmin, mut cmax, mut rmax) = (usize::MAX, usize::MAX, 0usize, 0usize);
        for (z, &(ca, ra, cb, rb)) in banded.iter().zip(&windows) {
            mark_zone(z, cs, w, h, &mut mark);
            for r in ra..=rb {
                for c in ca..=cb {
                    if !std::mem::take(&mut mark[r * w + c]) {
                        continue;
                    }
                    let (glo, ghi) = ground_range(terrain, data, source, c, r);
                    let lo = z.floor.map_or(f64::NEG_INFINITY, |f| match f.reference {
                        Reference::Msl => f.m,
                        Reference::Agl => glo + f.m,
                    });
                    let hi = z.ceiling.map_or(f64::INFINITY, |f| match f.reference {
                        Reference::Msl => f.m,
                        Reference::Agl => ghi + f.m,
                    });
                    let b = &mut cells[(r - ur0) * uw + (c - uc0)];
                    *b = (b.0.min(lo), b.1.max(hi));
                    (cmin, rmin, cmax, rmax) = (cmin.min(c), rmin.min(r), cmax.max(c), rmax.max(r));
                }
            }
        }
        let cell = |c: usize, r: usize| -> (f64, f64) {
            let (dc, dr) = (c.wrapping_sub(uc0), r.wrapping_sub(ur0));
            if dc < uw && dr < uh {
                cells[dr * uw + dc]
            } else {
                empty
            }
        };
        if cmin == usize::MAX {
            return None;
        }
        // Quads with a corner in [cmin, cmax] x [rmin, rmax] (quad (c, r) has the corners
        // (c..=c+1, r..=r+1); quads run 0..=w-2).
        let (qc0, qr0) = (cmin.saturating_sub(1), rmin.saturating_sub(1));
        let (qc1, qr1) = (cmax.min(w - 2), rmax.min(h - 2));
        let (qw, qh) = (qc1 + 1 - qc0, qr1 + 1 - qr0);
        let mut quad = vec![(f64::INFINITY, f64::NEG_INFINITY); qw * qh];
        for r in 0..qh {
            for c in 0..qw {
                let (cc, rr) = (qc0 + c, qr0 + r);
                let q = &mut quad[r * qw + c];
                for b in [
                    cell(cc, rr),
                    cell(cc + 1, rr),
                    cell(cc, rr + 1),
                    cell(cc + 1, rr + 1),
                ] {
                    *q = (q.0.min(b.0), q.1.max(b.1));
                }
            }
        }
        Some(Self {
            c0: qc0,
            r0: qr0,
            w: qw,
            h: qh,
            width: w,
            quad,
            zones: Zones { zones: banded },
        })
    }

    /// The forbidden band `(lo, hi)` (m MSL) of the bilinear quad `(c, r)` (the cell of its
    /// north-west corner, as in [`Terrain::elevation_at`]), if any zone applies there.
    #[inline]
    pub fn at(&self, c: usize, r: usize) -> Option<(f64, f64)> {
        let (dc, dr) = (c.wrapping_sub(self.c0), r.wrapping_sub(self.r0));
        if dc >= self.w || dr >= self.h {
            return None;
        }
        let b = self.quad[dr * self.w + dc];
        (b.0 <= b.1).then_some(b)
    }

    /// The workspace width (cells) the bands were built for.
    pub fn width(&self) -> usize {
        self.width
    }

    /// The zones with a floor or a ceiling behind the bands.
    pub fn zones(&self) -> &Zones {
        &self.zones
    }
}

/// The lowest and highest ground (m) over cell `(c, r)`'s bilinear neighbourhood: its 3 x 3
/// cells on the workspace (valid ones), and the source DEM under the square of those cells
/// (infinite both ways where the source has no value there).
fn ground_range(
    terrain: &Terrain,
    data: &[f32],
    source: Option<&crate::terrain::SourceDem>,
    c: usize,
    r: usize,
) -> (f64, f64) {
    let (w, h) = (terrain.width(), terrain.height());
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for rr in r.saturating_sub(1)..=(r + 1).min(h - 1) {
        for cc in c.saturating_sub(1)..=(c + 1).min(w - 1) {
            let v = f64::from(data[rr * w + cc]);
            if v.is_finite() {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
    }
    if let Some(src) = source {
        let cs = terrain.cell_size();
        let (xc, yc) = terrain.cell_center(c, r);
        match src.range_over(xc - 1.5 * cs, yc - 1.5 * cs, xc + 1.5 * cs, yc + 1.5 * cs) {
            Some((a, b)) => {
                lo = lo.min(a);
                hi = hi.max(b);
            }
            None => return (f64::NEG_INFINITY, f64::INFINITY),
        }
    }
    if lo > hi {
        // No valid ground at all (a closed neighbourhood): the whole column.
        return (f64::NEG_INFINITY, f64::INFINITY);
    }
    (lo, hi)
}

/// Marks as no-fly (`NaN`) every cell of `terrain` that a zone's polygon touches (the cell's
/// square and the polygon intersect); returns how many cells were closed that were not already.
/// Every point inside a polygon then lies in a closed cell, so the bilinear terrain there is
/// undefined and no planner flies through it.
pub fn close_zones(terrain: &mut Terrain, zones: &Zones) -> usize {
    let (w, h) = (terrain.width(), terrain.height());
    let cs = terrain.cell_size();
    let mut mark = vec![false; w * h];
    for z in &zones.zones {
        mark_zone(z, cs, w, h, &mut mark);
    }
    let mut closed = 0;
    for (v, &m) in terrain.elevation_mut().data_mut().iter_mut().zip(&mark) {
        if m && !v.is_nan() {
            *v = f32::NAN;
            closed += 1;
        }
    }
    terrain.nodata.no_fly_cells += closed;
    closed
}

/// Marks in `mark` (a `w` x `h` grid of cells `cs` m wide, row 0 north) every cell that the
/// zone's polygons touch: the cells an edge passes through and those whose centre is inside.
fn mark_zone(z: &ZoneXY, cs: f64, w: usize, h: usize, mark: &mut [bool]) {
    for poly in &z.polygons {
        // Boundary: every cell an edge passes through (supercover walk).
        for ring in poly {
            for i in 0..ring.len() {
                supercover(ring[i], ring[(i + 1) % ring.len()], cs, w, h, mark);
            }
        }
        // Interior: cells whose centre is inside (even-odd over the polygon's rings), by
        // scanlines through the rows' centres.
        let y_lo = poly[0].iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
        let y_hi = poly[0]
            .iter()
            .map(|p| p.1)
            .fold(f64::NEG_INFINITY, f64::max);
        let mut xs = Vec::new();
        for r in 0..h {
            let yc = (h as f64 - r as f64 - 0.5) * cs;
            if yc < y_lo || yc > y_hi {
                continue;
            }
            xs.clear();
            for ring in poly {
                for i in 0..ring.len() {
                    let (a, b) = (ring[i], ring[(i + 1) % ring.len()]);
                    if (a.1 > yc) != (b.1 > yc) {
                        xs.push(a.0 + (yc - a.1) * (b.0 - a.0) / (b.1 - a.1));
                    }
                }
            }
            xs.sort_by(f64::total_cmp);
            for pair in xs.chunks_exact(2) {
                // Centres (c + 0.5) cs within [pair[0], pair[1]].
                let c0 = ((pair[0] / cs - 0.5).ceil().max(0.0) as usize).min(w);
                let c1 = (((pair[1] / cs - 0.5).floor() + 1.0).max(0.0) as usize).min(w);
                for c in c0..c1.max(c0) {
                    mark[r * w + c] = true;
                }
            }
        }
    }
}

/// Marks every cell the segment `a → b` (workspace metres) passes through; at a corner both
/// neighbours are marked too (conservative). The segment is clipped to the grid first.
fn supercover(a: (f64, f64), b: (f64, f64), cs: f64, w: usize, h: usize, mark: &mut [bool]) {
    // Cell coordinates: u east, v north, both in cells from the SW corner.
    let (mut u0, mut v0, mut u1, mut v1) = (a.0 / cs, a.1 / cs, b.0 / cs, b.1 / cs);
    let (wf, hf) = (w as f64, h as f64);
    // Liang–Barsky clip to [0, w] x [0, h].
    let (du, dv) = (u1 - u0, v1 - v0);
    let (mut t0, mut t1) = (0.0_f64, 1.0_f64);
    for (p, q) in [(-du, u0), (du, wf - u0), (-dv, v0), (dv, hf - v0)] {
        if p == 0.0 {
            if q < 0.0 {
                return;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    if t0 > t1 {
        return;
    }
    (u0, v0, u1, v1) = (u0 + t0 * du, v0 + t0 * dv, u0 + t1 * du, v0 + t1 * dv);
    let cell = |u: f64, v: f64| -> (i64, i64) {
        (
            (u.floor() as i64).clamp(0, w as i64 - 1),
            (v.floor() as i64).clamp(0, h as i64 - 1),
        )
    };
    let set = |c: i64, rv: i64, mark: &mut [bool]| {
        if (0..w as i64).contains(&c) && (0..h as i64).contains(&rv) {
            let row = h - 1 - rv as usize;
            mark[row * w + c as usize] = true;
        }
    };
    let (mut c, mut rv) = cell(u0, v0);
    let (ce, re) = cell(u1, v1);
    let (du, dv) = (u1 - u0, v1 - v0);
    let su: i64 = if du > 0.0 { 1 } else { -1 };
    let sv: i64 = if dv > 0.0 { 1 } else { -1 };
    let next = |k: i64, s: i64, c0: f64, d: f64| -> f64 {
        if d == 0.0 {
            f64::INFINITY
        } else {
            let edge = if s > 0 { k + 1 } else { k } as f64;
            (edge - c0) / d
        }
    };
    let mut tu = next(c, su, u0, du);
    let mut tv = next(rv, sv, v0, dv);
    set(c, rv, mark);
    // At most one step per crossed cell line.
    let steps = (ce - c).unsigned_abs() + (re - rv).unsigned_abs() + 2;
    for _ in 0..steps {
        if c == ce && rv == re {
            break;
        }
        if (tu - tv).abs() < 1e-12 {
            // Through a corner: both side cells too.
            set(c + su, rv, mark);
            set(c, rv + sv, mark);
            c += su;
            rv += sv;
            tu = next(c, su, u0, du);
            tv = next(rv, sv, v0, dv);
        } else if tu < tv {
            c += su;
            tu = next(c, su, u0, du);
        } else {
            rv += sv;
            tv = next(rv, sv, v0, dv);
        }
        set(c, rv, mark);
    }
}

/// Closes (`NaN`) every cell whose elevation plus `margin_m` exceeds `max_msl_m`: no point of
/// such a cell's bilinear neighbourhood can be flown at the margin below the ceiling. Returns
/// how many cells were closed.
pub fn close_above(terrain: &mut Terrain, max_msl_m: f64, margin_m: f64) -> usize {
    let mut closed = 0;
    for v in terrain.elevation_mut().data_mut() {
        if !v.is_nan() && f64::from(*v) + margin_m > max_msl_m {
            *v = f32::NAN;
            closed += 1;
        }
    }
    terrain.nodata.no_fly_cells += closed;
    closed
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn flat() -> Terrain {
        Terrain::from_fn(60, 40, 30.0, "flat", |_, _| 100.0).unwrap()
    }

    fn square_zone(t: &Terrain, x0: f64, y0: f64, x1: f64, y1: f64) -> Zone {
        let ll = |x: f64, y: f64| t.to_latlon(x, y).unwrap();
        Zone {
            name: "sq".into(),
            polygons: vec![vec![vec![ll(x0, y0), ll(x1, y0), ll(x1, y1), ll(x0, y1)]]],
            floor: None,
            ceiling: None,
        }
    }

    #[test]
    fn geojson_zones_parse_with_limits_and_bad_input_is_named() {
        let text = r#"{"type":"FeatureCollection","features":[
          {"type":"Feature","properties":{"name":"range","floor_m":100,"ceiling_m":3000,
            "reference":"AGL","ceiling_reference":"MSL"},
           "geometry":{"type":"Polygon","coordinates":[[[3,0],[3.01,0],[3.01,0.01],[3,0]]]}},
          {"type":"Feature","properties":null,
           "geometry":{"type":"MultiPolygon","coordinates":[[[[3,0],[3.01,0],[3.01,0.01]]]]}}]}"#;
        let z = parse_geojson(text, "zones.geojson").unwrap();
        assert_eq!(z.len(), 2);
        assert_eq!(z[0].name, "range");
        assert_eq!(
            z[0].floor,
            Some(Limit {
                m: 100.0,
                reference: Reference::Agl
            })
        );
        assert_eq!(z[0].ceiling.unwrap().reference, Reference::Msl);
        assert_eq!(z[0].polygons[0][0].len(), 3, "closing position dropped");
        assert_eq!(z[1].name, "zones.geojson #2");
        assert!(z[1].floor.is_none() && z[1].ceiling.is_none());
        for (bad, what) in [
            (r#"{"type":"Point","coordinates":[3,0]}"#, "Point"),
            (
                r#"{"type":"Polygon","coordinates":[[[3,0],[3,0]]]}"#,
                "3 distinct",
            ),
            (
                r#"{"type":"Polygon","coordinates":[[[0,95],[1,0],[2,0]]]}"#,
                "[lon, lat]",
            ),
            (
                r#"{"type":"Feature","properties":{"name":"z","floor_m":500,"ceiling_m":100},
                  "geometry":{"type":"Polygon","coordinates":[[[3,0],[3.01,0],[3.01,0.01]]]}}"#,
                "below ceiling_m",
            ),
            (
                r#"{"type":"Feature","properties":{"reference":"QNH","floor_m":5},
                  "geometry":{"type":"Polygon","coordinates":[[[3,0],[3.01,0],[3.01,0.01]]]}}"#,
                "MSL",
            ),
            ("not json", "not GeoJSON"),
        ] {
            let e = parse_geojson(bad, "f").unwrap_err().to_string();
            assert!(e.contains(what), "{bad}: {e}");
        }
    }

    #[test]
    fn closed_cells_cover_every_point_of_the_zone_and_the_checker_sees_entries() {
        let mut t = flat();
        let z = square_zone(&t, 400.0, 300.0, 815.0, 700.0);
        let zones = Zones::project(&t, &[z]).unwrap();
        let n = close_zones(&mut t, &zones);
        assert!(n > 0);
        for i in 0..=100 {
            for j in 0..=100 {
                let (x, y) = (400.0 + 4.15 * i as f64, 300.0 + 4.0 * j as f64);
                assert!(t.elevation_at(x, y).is_none(), "({x}, {y}) is flyable");
            }
        }
        // Far cells stay open.
        assert!(t.elevation_at(100.0, 100.0).is_some());
        assert!(t.elevation_at(1500.0, 1000.0).is_some());
        let g = |_: f64, _: f64| Some(100.0);
        // A chord through the zone whose ends are both outside is caught.
        let e = zones
            .first_entry(&[[300.0, 500.0, 200.0], [1000.0, 500.0, 200.0]], &g)
            .unwrap();
        assert_eq!(e.zone, "sq");
        assert_eq!(e.sample, 0);
        assert!(
            zones
                .first_entry(&[[300.0, 900.0, 200.0], [1000.0, 900.0, 200.0]], &g)
                .is_none()
        );
    }

    #[test]
    fn floors_and_ceilings_bound_the_zone() {
        let t = flat();
        let mut z = square_zone(&t, 400.0, 300.0, 800.0, 700.0);
        z.floor = Some(Limit {
            m: 200.0,
            reference: Reference::Agl,
        });
        z.ceiling = Some(Limit {
            m: 500.0,
            reference: Reference::Msl,
        });
        let zones = Zones::project(&t, &[z]).unwrap();
        let g = |_: f64, _: f64| Some(100.0);
        let through =
            |alt: f64| zones.first_entry(&[[300.0, 500.0, alt], [1000.0, 500.0, alt]], &g);
        assert!(through(250.0).is_none(), "under the floor (300 m MSL)");
        assert!(through(350.0).is_some());
        assert!(through(600.0).is_none(), "over the ceiling");
        // Climbing through the floor inside the zone.
        assert!(
            zones
                .first_entry(&[[600.0, 500.0, 250.0], [650.0, 500.0, 350.0]], &g)
                .is_some()
        );
    }

    #[test]
    fn holes_are_open_and_max_msl_closes_high_cells() {
        let t = flat();
        let ll = |x: f64, y: f64| t.to_latlon(x, y).unwrap();
        let z = Zone {
            name: "ring".into(),
            polygons: vec![vec![
                vec![
                    ll(100.0, 100.0),
                    ll(1700.0, 100.0),
                    ll(1700.0, 1100.0),
                    ll(100.0, 1100.0),
                ],
                vec![
                    ll(500.0, 400.0),
                    ll(1300.0, 400.0),
                    ll(1300.0, 800.0),
                    ll(500.0, 800.0),
                ],
            ]],
            floor: None,
            ceiling: None,
        };
        let zones = Zones::project(&t, &[z]).unwrap();
        assert!(zones.containing(300.0, 300.0).is_some());
        assert!(zones.containing(900.0, 600.0).is_none());
        let mut t2 = t.clone();
        close_zones(&mut t2, &zones);
        assert!(t2.elevation_at(900.0, 600.0).is_some(), "hole stays open");
        let mut hill = Terrain::from_fn(20, 20, 30.0, "hill", |x, _| x).unwrap();
        let n = close_above(&mut hill, 400.0, 50.0);
        assert!(n > 0);
        assert!(hill.elevation_at(500.0, 300.0).is_none());
        assert!(hill.elevation_at(200.0, 300.0).is_some());
    }

    #[test]
    fn banded_zones_stay_open_and_their_bands_cover_the_exact_limits() {
        // A hill, so that AGL limits vary over the zone.
        let t0 = Terrain::from_fn(60, 40, 30.0, "hill", |x, y| 100.0 + 0.2 * x + 0.1 * y).unwrap();
        let mut z = square_zone(&t0, 400.0, 300.0, 815.0, 700.0);
        z.floor = Some(Limit {
            m: 200.0,
            reference: Reference::Agl,
        });
        z.ceiling = Some(Limit {
            m: 900.0,
            reference: Reference::Msl,
        });
        let column = square_zone(&t0, 1200.0, 300.0, 1400.0, 500.0);
        let zones = Zones::project(&t0, &[z, column]).unwrap();
        let mut t = t0.clone();
        let closed = t.set_airspace(zones.clone());
        let mut only_column = t0.clone();
        let want = close_zones(
            &mut only_column,
            &Zones {
                zones: vec![zones.zones[1].clone()],
            },
        );
        assert_eq!(
            closed, want,
            "only the zone without floor and ceiling is closed"
        );
        assert!(
            t.elevation_at(600.0, 500.0).is_some(),
            "the banded zone stays open"
        );
        assert!(t.elevation_at(1300.0, 400.0).is_none());
        for i in 0..=50 {
            for j in 0..=50 {
                let (x, y) = (400.0 + 8.3 * i as f64, 300.0 + 8.0 * j as f64);
                let g = t.elevation_at(x, y).unwrap();
                let (lo, hi) = t.band_at(x, y).expect("a band inside the zone");
                assert!(lo <= g + 200.0 && hi >= 900.0, "({x}, {y}): {lo}..{hi}");
            }
        }
        assert!(t.band_at(100.0, 100.0).is_none(), "far away");
        // The 2D planners' copy closes the banded zone too.
        let c = t.with_band_columns_closed().unwrap();
        assert!(c.elevation_at(600.0, 500.0).is_none() && c.bands().is_none());
        // The checks: under the floor (with the margin and the allowance) and over the
        // ceiling pass, inside fails.
        let a = crate::plan::Aircraft {
            safety_margin_m: 30.0,
            ..Default::default()
        };
        let cl = crate::plan::collision::Clearance::of(&a);
        let (lo, hi) = t.band_at(600.0, 500.0).unwrap();
        let m = cl.band_margin();
        assert!(cl.check_band(&t, 600.0, 500.0, lo - m, lo - m).is_ok());
        assert!(
            cl.check_band(&t, 600.0, 500.0, lo - m + 0.1, lo - m + 0.1)
                .is_err()
        );
        assert!(cl.check_band(&t, 600.0, 500.0, hi + m, hi + m).is_ok());
        // A chord from under the floor to over the ceiling fails at its far end.
        assert!(
            cl.check_band(&t, 600.0, 500.0, lo - m - 1.0, hi + m + 1.0)
                .is_err()
        );
    }

    proptest! {
        /// Every point of a random triangle with a floor and a ceiling AGL has a band at least
        /// as wide as the exact limits over the bilinear ground there.
        #[test]
        fn random_banded_triangles_are_covered_conservatively(
            ax in 0.0..1800.0f64, ay in 0.0..1200.0f64,
            bx in 0.0..1800.0f64, by in 0.0..1200.0f64,
            cx in 0.0..1800.0f64, cy in 0.0..1200.0f64,
            s in 0.0..1.0f64, r in 0.0..1.0f64, f in 10.0..500.0f64, d in 1.0..500.0f64,
        ) {
            let area = ((bx - ax) * (cy - ay) - (by - ay) * (cx - ax)).abs();
            prop_assume!(area > 1.0);
            let mut t = Terrain::from_fn(60, 40, 30.0, "bumps", |x, y| {
                300.0 + 80.0 * (x / 97.0).sin() * (y / 61.0).cos()
            })
            .unwrap();
            let ll = |x: f64, y: f64| t.to_latlon(x, y).unwrap();
            let agl = |m: f64| Some(Limit { m, reference: Reference::Agl });
            let z = Zone {
                name: "tri".into(),
                polygons: vec![vec![vec![ll(ax, ay), ll(bx, by), ll(cx, cy)]]],
                floor: agl(f),
                ceiling: agl(f + d),
            };
            let zones = Zones::project(&t, &[z]).unwrap();
            t.set_airspace(zones.clone());
            let p = &zones.zones[0].polygons[0][0];
            let (u, v) = if s + r > 1.0 { (1.0 - s, 1.0 - r) } else { (s, r) };
            let x = p[0].0 + u * (p[1].0 - p[0].0) + v * (p[2].0 - p[0].0);
            let y = p[0].1 + u * (p[1].1 - p[0].1) + v * (p[2].1 - p[0].1);
            let g = t.elevation_at(x, y).unwrap();
            let (lo, hi) = t.band_at(x, y).unwrap();
            prop_assert!(lo <= g + f + 1e-9 && hi >= g + f + d - 1e-9, "{lo}..{hi} at {g}");
        }

        /// Every point of a random triangle lies in a closed cell's neighbourhood (the terrain
        /// is undefined there), and is found by `containing`.
        #[test]
        fn random_triangles_are_closed_conservatively(
            ax in 0.0..1800.0f64, ay in 0.0..1200.0f64,
            bx in 0.0..1800.0f64, by in 0.0..1200.0f64,
            cx in 0.0..1800.0f64, cy in 0.0..1200.0f64,
            s in 0.0..1.0f64, r in 0.0..1.0f64,
        ) {
            let area = ((bx - ax) * (cy - ay) - (by - ay) * (cx - ax)).abs();
            prop_assume!(area > 1.0);
            let mut t = flat();
            let ll = |x: f64, y: f64| t.to_latlon(x, y).unwrap();
            let z = Zone {
                name: "tri".into(),
                polygons: vec![vec![vec![ll(ax, ay), ll(bx, by), ll(cx, cy)]]],
                floor: None,
                ceiling: None,
            };
            let zones = Zones::project(&t, &[z]).unwrap();
            close_zones(&mut t, &zones);
            // A point of the projected triangle (barycentric).
            let p = &zones.zones[0].polygons[0][0];
            let (u, v) = if s + r > 1.0 { (1.0 - s, 1.0 - r) } else { (s, r) };
            let x = p[0].0 + u * (p[1].0 - p[0].0) + v * (p[2].0 - p[0].0);
            let y = p[0].1 + u * (p[1].1 - p[0].1) + v * (p[2].1 - p[0].1);
            prop_assert!(t.elevation_at(x, y).is_none(), "({x}, {y}) flyable");
        }
    }
}
