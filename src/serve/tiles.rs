//! Web Mercator XYZ map tiles rendered from the server's own sources (no internet needed):
//! `hillshade` (grey shading), `relief` (hypsometric tint × shading) and `terrain`
//! (terrain-RGB in the Terrarium encoding, for MapLibre's 3D terrain), 256 × 256 PNG each,
//! behind a byte-bounded cache.
//!
//! Each tile pixel's centre is converted to lat/lon, then to the workspace of the first source
//! holding it; the projection is evaluated on a 17 × 17 lattice and interpolated inside each
//! 16-pixel block (the error is far below a pixel at every zoom a DEM supports). Colours are
//! sampled bilinearly from the source's precomputed shading; pixels off every source are
//! transparent (`terrain`: the lowest served elevation, opaque, as MapLibre ignores alpha).

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use axum::body::Bytes;
use axum::extract::{Path, State};
use axum::http::{HeaderMap, HeaderValue, header};
use axum::response::{IntoResponse, Response};

use super::AppState;
use super::api::ApiError;
use super::workspace::{LatLonBox, Source};

/// Tile edge in pixels.
pub(crate) const TILE: usize = 256;
/// Deepest zoom served.
pub(crate) const MAX_ZOOM: u32 = 22;
const BLOCK: usize = 16;

/// Which picture.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) enum Kind {
    Hillshade,
    Relief,
    Terrain,
}

impl Kind {
    fn parse(s: &str) -> Option<Kind> {
        match s {
            "hillshade" => Some(Kind::Hillshade),
            "relief" => Some(Kind::Relief),
            "terrain" => Some(Kind::Terrain),
            _ => None,
        }
    }
}

/// Longitude of the west edge of tile column `x` at zoom `z` (degrees).
pub(crate) fn tile_lon(x: f64, z: u32) -> f64 {
    x / f64::from(1u32 << z) * 360.0 - 180.0
}

/// Latitude of the north edge of tile row `y` at zoom `z` (degrees).
pub(crate) fn tile_lat(y: f64, z: u32) -> f64 {
    let n = std::f64::consts::PI * (1.0 - 2.0 * y / f64::from(1u32 << z));
    n.sinh().atan().to_degrees()
}

/// Terrarium encoding of an elevation (m): `h = R·256 + G + B/256 − 32768`.
pub(crate) fn terrarium(h: f64) -> [u8; 3] {
    let v = (h + 32768.0).clamp(0.0, 65535.996);
    let i = v.floor();
    let r = (i / 256.0).floor();
    let g = i - r * 256.0;
    let b = ((v - i) * 256.0).floor().min(255.0);
    [r as u8, g as u8, b as u8]
}

fn bilinear_rgb(g: &crate::grid::Grid<[u8; 3]>, fc: f64, fr: f64) -> [u8; 3] {
    let (w, h) = (g.width(), g.height());
    let fc = fc.clamp(0.0, (w - 1) as f64);
    let fr = fr.clamp(0.0, (h - 1) as f64);
    let c0 = (fc as usize).min(w.saturating_sub(2));
    let r0 = (fr as usize).min(h.saturating_sub(2));
    let (tx, ty) = (fc - c0 as f64, fr - r0 as f64);
    let (c1, r1) = ((c0 + 1).min(w - 1), (r0 + 1).min(h - 1));
    let (a, b, c, d) = (g.at(c0, r0), g.at(c1, r0), g.at(c0, r1), g.at(c1, r1));
    let mut o = [0u8; 3];
    for i in 0..3 {
        let top = f64::from(a[i]) * (1.0 - tx) + f64::from(b[i]) * tx;
        let bot = f64::from(c[i]) * (1.0 - tx) + f64::from(d[i]) * tx;
        o[i] = (top * (1.0 - ty) + bot * ty).round().clamp(0.0, 255.0) as u8;
    }
    o
}

/// Renders one tile as RGBA pixels (row 0 north).
pub(crate) fn render(sources: &[Source], kind: Kind, z: u32, x: u32, y: u32) -> Vec<u8> {
    let mut px = vec![0u8; TILE * TILE * 4];
    let floor = sources
        .iter()
        .map(|s| s.base.terrain.elevation_range().0)
        .fold(f64::INFINITY, f64::min);
    if kind == Kind::Terrain {
        let c = terrarium(if floor.is_finite() { floor } else { 0.0 });
        for p in px.chunks_exact_mut(4) {
            p.copy_from_slice(&[c[0], c[1], c[2], 255]);
        }
    }
    let tb = LatLonBox {
        west: tile_lon(f64::from(x), z),
        east: tile_lon(f64::from(x) + 1.0, z),
        north: tile_lat(f64::from(y), z),
        south: tile_lat(f64::from(y) + 1.0, z),
    };
    let mut done = vec![false; TILE * TILE];
    let n = TILE / BLOCK + 1;
    for s in sources.iter().filter(|s| s.bounds.intersects(&tb)) {
        let t = &s.base.terrain;
        // Workspace coordinates on the lattice of block corners (pixel-centre positions).
        let mut lattice = Vec::with_capacity(n * n);
        for j in 0..n {
            let py = (j * BLOCK) as f64 + 0.5;
            let lat = tile_lat(f64::from(y) + py / TILE as f64, z);
            for i in 0..n {
                let pxx = (i * BLOCK) as f64 + 0.5;
                let lon = tile_lon(f64::from(x) + pxx / TILE as f64, z);
                lattice.push(t.from_latlon(lat, lon).unwrap_or((f64::NAN, f64::NAN)));
            }
        }
        for row in 0..TILE {
            let (j, fy) = (
                (row / BLOCK).min(n - 2),
                (row % BLOCK) as f64 / BLOCK as f64,
            );
            for col in 0..TILE {
                let k = row * TILE + col;
                if done[k] {
                    continue;
                }
                let (i, fx) = (
                    (col / BLOCK).min(n - 2),
                    (col % BLOCK) as f64 / BLOCK as f64,
                );
                let q = |a: usize, b: usize| lattice[b * n + a];
                let (p00, p10, p01, p11) = (q(i, j), q(i + 1, j), q(i, j + 1), q(i + 1, j + 1));
                let lerp = |a: f64, b: f64, c: f64, d: f64| {
                    (a * (1.0 - fx) + b * fx) * (1.0 - fy) + (c * (1.0 - fx) + d * fx) * fy
                };
                let wx = lerp(p00.0, p10.0, p01.0, p11.0);
                let wy = lerp(p00.1, p10.1, p01.1, p11.1);
                let Some(h) = t.elevation_at(wx, wy) else {
                    continue;
                };
                done[k] = true;
                let o = &mut px[k * 4..k * 4 + 4];
                match kind {
                    Kind::Terrain => {
                        let c = terrarium(h);
                        o.copy_from_slice(&[c[0], c[1], c[2], 255]);
                    }
                    Kind::Relief => {
                        let (fc, fr) = t.to_cell(wx, wy);
                        let c = bilinear_rgb(&s.relief, fc, fr);
                        o.copy_from_slice(&[c[0], c[1], c[2], 255]);
                    }
                    Kind::Hillshade => {
                        let (fc, fr) = t.to_cell(wx, wy);
                        let c = bilinear_rgb(&s.shade, fc, fr);
                        o.copy_from_slice(&[c[0], c[1], c[2], 255]);
                    }
                }
            }
        }
    }
    px
}

/// PNG-encodes RGBA pixels.
pub(crate) fn encode_png(rgba: &[u8], w: usize, h: usize) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, w as u32, h as u32);
        enc.set_color(png::ColorType::Rgba);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Fast);
        let mut wr = enc.write_header().map_err(|e| e.to_string())?;
        wr.write_image_data(rgba).map_err(|e| e.to_string())?;
    }
    Ok(out)
}

type Key = (Kind, u32, u32, u32);

/// Rendered tiles, bounded in bytes; the least recently used go first.
pub(crate) struct TileCache {
    inner: Mutex<CacheInner>,
    capacity: usize,
}

#[derive(Default)]
struct CacheInner {
    map: HashMap<Key, (Bytes, u64)>,
    bytes: usize,
    tick: u64,
    hits: u64,
    misses: u64,
}

impl TileCache {
    pub(crate) fn new(capacity: usize) -> Self {
        Self {
            inner: Mutex::new(CacheInner::default()),
            capacity,
        }
    }

    fn get(&self, k: &Key) -> Option<Bytes> {
        let mut g = self.inner.lock().unwrap_or_else(|p| p.into_inner());
        g.tick += 1;
        let tick = g.tick;
        match g.map.get_mut(k) {
            Some(e) => {
                e.1 = tick;
                let b = e.0.clone();
                g.hits += 1;
                Some(b)
            }
            None => {
                g.misses += 1;
                None
            }
        }
    }

    fn put(&self, k: Key, b: Bytes) {
        if b.len() > self.capacity {
            return;
        }
        let mut g = self.inner.lock().unwrap_or_else(|p| p.into_inner());
        g.tick += 1;
        let tick = g.tick;
        g.bytes += b.len();
        if let Some(old) = g.map.insert(k, (b, tick)) {
            g.bytes -= old.0.len();
        }
        if g.bytes > self.capacity {
            // Evict the oldest until 90 % full.
            let mut ages: Vec<(u64, Key)> = g.map.iter().map(|(k, v)| (v.1, *k)).collect();
            ages.sort_unstable_by_key(|a| a.0);
            let target = self.capacity / 10 * 9;
            for (_, k) in ages {
                if g.bytes <= target {
                    break;
                }
                if let Some(v) = g.map.remove(&k) {
                    g.bytes -= v.0.len();
                }
            }
        }
    }

    /// (tiles, bytes, hits, misses).
    pub(crate) fn stats(&self) -> (usize, usize, u64, u64) {
        let g = self.inner.lock().unwrap_or_else(|p| p.into_inner());
        (g.map.len(), g.bytes, g.hits, g.misses)
    }
}

/// `GET /tiles/{kind}/{z}/{x}/{y}.png`.
pub(crate) async fn tile(
    State(state): State<Arc<AppState>>,
    Path((kind, z, x, y)): Path<(String, String, String, String)>,
) -> Result<Response, ApiError> {
    let k = Kind::parse(&kind).ok_or_else(|| {
        ApiError::bad_request(format!(
            "unknown tile kind '{kind}'; known: hillshade, relief, terrain"
        ))
    })?;
    let y = y.strip_suffix(".png").ok_or_else(|| {
        ApiError::bad_request(format!("tile '{y}': tiles are PNG, ask for {{y}}.png"))
    })?;
    let num = |s: &str, what: &str| -> Result<u32, ApiError> {
        s.parse::<u32>().map_err(|_| {
            ApiError::bad_request(format!("tile {what} '{s}' is not a non-negative integer"))
        })
    };
    let (z, x, y) = (num(&z, "zoom")?, num(&x, "column")?, num(y, "row")?);
    if z > MAX_ZOOM {
        return Err(ApiError::bad_request(format!(
            "tile zoom {z} is beyond the deepest served zoom {MAX_ZOOM}"
        )));
    }
    let n = 1u64 << z;
    if u64::from(x) >= n || u64::from(y) >= n {
        return Err(ApiError::bad_request(format!(
            "tile {z}/{x}/{y} does not exist: at zoom {z} columns and rows run 0..{}",
            n - 1
        )));
    }
    let key = (k, z, x, y);
    let bytes = match state.tiles.get(&key) {
        Some(b) => b,
        None => {
            let st = state.clone();
            let png = tokio::task::spawn_blocking(move || {
                let rgba = render(&st.sources.list, k, z, x, y);
                encode_png(&rgba, TILE, TILE)
            })
            .await
            .map_err(|e| ApiError::bad_request(format!("tile rendering failed: {e}")))?
            .map_err(ApiError::bad_request)?;
            let b = Bytes::from(png);
            state.tiles.put(key, b.clone());
            b
        }
    };
    let mut h = HeaderMap::new();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static("image/png"));
    h.insert(
        header::CACHE_CONTROL,
        HeaderValue::from_static("public, max-age=300"),
    );
    Ok((h, bytes).into_response())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mercator_edges() {
        assert_eq!(tile_lon(0.0, 0), -180.0);
        assert_eq!(tile_lon(1.0, 0), 180.0);
        assert!((tile_lat(0.0, 0) - 85.051_128_78).abs() < 1e-6);
        assert!(tile_lat(1.0, 1).abs() < 1e-12);
    }

    #[test]
    fn terrarium_round_trips() {
        for h in [-500.0, 0.0, 0.5, 123.25, 8848.0] {
            let [r, g, b] = terrarium(h);
            let back = f64::from(r) * 256.0 + f64::from(g) + f64::from(b) / 256.0 - 32768.0;
            assert!((back - h).abs() <= 1.0 / 256.0, "{h} -> {back}");
        }
    }

    #[test]
    fn cache_evicts_oldest_within_bytes() {
        let c = TileCache::new(100);
        c.put((Kind::Terrain, 0, 0, 0), Bytes::from(vec![0u8; 40]));
        c.put((Kind::Terrain, 1, 0, 0), Bytes::from(vec![0u8; 40]));
        assert!(c.get(&(Kind::Terrain, 0, 0, 0)).is_some());
        c.put((Kind::Terrain, 2, 0, 0), Bytes::from(vec![0u8; 40]));
        let (n, bytes, _, _) = c.stats();
        assert!(bytes <= 100 && n == 2, "{n} {bytes}");
        assert!(
            c.get(&(Kind::Terrain, 0, 0, 0)).is_some(),
            "recently used kept"
        );
        assert!(c.get(&(Kind::Terrain, 1, 0, 0)).is_none(), "oldest evicted");
    }
}
