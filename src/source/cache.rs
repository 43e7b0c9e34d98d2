//! The workspace cache: a corridor's workspace and valley map, kept on disk so that a second
//! plan in the same area skips reading, resampling, void filling and valley detection.
//!
//! An entry is keyed by everything the result depends on: the identity of every source member
//! (path, size and modification time; for a COG the URL, length and `ETag`/`Last-Modified`),
//! the `--crs`/`--z-unit` overrides, the terrain parameters, the window and the valley
//! detector's parameters, and the crate version. The key text itself is stored in the entry
//! and compared on reading (the file name is only its hash). An entry is one file: a magic, the
//! payload length, the payload (a JSON header, then the grids as little-endian bytes) and an
//! CRC-32 of the payload; it is written atomically (temporary file, fsync, rename).
//! A truncated, damaged or foreign entry is detected, removed and rebuilt — never trusted.
//! The valley map is rebuilt from the stored mask and score by [`ValleyMap::from_mask`]
//! (distance transform and nearest-point index are deterministic). The cache keeps at most
//! [`MAX_ENTRIES`] entries and [`MAX_BYTES`] bytes, dropping the least recently used.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde_json::{Value, json};

use crate::dem::MAX_CELLS;
use crate::grid::{Crs, GeoTransform, Grid};
use crate::terrain::{NodataReport, SourceDem, Terrain};
use crate::valley::ValleyMap;

/// Largest number of workspace entries kept.
pub const MAX_ENTRIES: usize = 64;

/// Largest total size of the workspace entries (bytes).
pub const MAX_BYTES: u64 = 2 << 30;

/// Format 02: the payload's checksum is a CRC-32 (crc32fast, SIMD: 1.7 ms against 26 ms for the
/// byte-wise FNV-1a of format 01 on a 15 MB entry). Entries of format 01 are rebuilt.
const MAGIC: &[u8; 8] = b"TWWSC02\0";

/// FNV-1a, 64 bit (file names; not for security).
pub(crate) fn fnv(bytes: &[u8]) -> u64 {
    fnv_fold(FNV_OFFSET, bytes)
}

const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;

/// The FNV-1a state `h` after `bytes`.
fn fnv_fold(mut h: u64, bytes: &[u8]) -> u64 {
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// What happened on a lookup.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lookup {
    /// Served from the cache.
    Hit,
    /// Not in the cache.
    Miss,
    /// An entry was there but damaged (or of another key): removed.
    Rebuilt,
}

/// A folder of workspace entries.
#[derive(Debug, Clone)]
pub struct WorkspaceCache {
    dir: PathBuf,
}

fn crs_text(c: &Crs) -> String {
    match c.epsg() {
        Some(code) => format!("EPSG:{code}"),
        None => c.proj4().to_string(),
    }
}

/// An `f64` as its bits (JSON numbers do not round-trip every `f64` exactly).
fn b(v: f64) -> u64 {
    v.to_bits()
}

fn fb(v: &Value) -> Option<f64> {
    v.as_u64().map(f64::from_bits)
}

fn f32s(g: &Grid<f32>, out: &mut impl Write) -> std::io::Result<()> {
    for v in g.data() {
        out.write_all(&v.to_le_bytes())?;
    }
    Ok(())
}

fn read_f32s(b: &[u8], w: usize, h: usize) -> Option<Grid<f32>> {
    if b.len() != w.checked_mul(h)?.checked_mul(4)? {
        return None;
    }
    let v: Vec<f32> = b
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    Grid::from_vec(w, h, v)
}

impl WorkspaceCache {
    /// The cache under `dir` (its `workspaces` subfolder).
    pub fn new(dir: &Path) -> WorkspaceCache {
        WorkspaceCache {
            dir: dir.join("workspaces"),
        }
    }

    /// The folder of the entries.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    fn file(&self, key: &str) -> PathBuf {
        self.dir.join(format!("{:016x}.ws", fnv(key.as_bytes())))
    }

    /// The entry for `key`, if present and intact; `source_crs` is the CRS of the source
    /// raster (the workspace's source DEM is in it).
    pub fn load(&self, key: &str, source_crs: &Crs) -> (Option<(Terrain, ValleyMap)>, Lookup) {
        match load_entry(&self.file(key), |b| decode(b, key, source_crs)) {
            Ok(v) => (Some(v), Lookup::Hit),
            Err(true) => (None, Lookup::Rebuilt),
            Err(false) => (None, Lookup::Miss),
        }
    }

    /// Stores an entry (atomically), then trims the cache; failures only cost a later rebuild.
    pub fn store(&self, key: &str, terrain: &Terrain, valleys: &ValleyMap) -> std::io::Result<()> {
        store_entry(
            &self.dir,
            &self.file(key),
            ("ws", MAX_ENTRIES, MAX_BYTES),
            |w| encode(key, terrain, valleys, w),
        )
    }
}

/// Writes the entry `file` in the cache folder `dir` atomically (creating the folder), then
/// trims the folder's entries with extension `ext` to `max_entries` and `max_bytes`, the least
/// recently used dropped first (this cache's and [`crate::visibility::cache`]'s policy).
pub(crate) fn store_entry(
    dir: &Path,
    file: &Path,
    (ext, max_entries, max_bytes): (&str, usize, u64),
    fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    crate::atomic::write_with(file, fill).map_err(std::io::Error::other)?;
    let Ok(rd) = std::fs::read_dir(dir) else {
        return Ok(());
    };
    let mut entries: Vec<(std::time::SystemTime, u64, PathBuf)> = rd
        .filter_map(|e| e.ok())
        .filter(|e| e.path().extension().is_some_and(|x| x == ext))
        .filter_map(|e| {
            let m = e.metadata().ok()?;
            Some((m.modified().ok()?, m.len(), e.path()))
        })
        .collect();
    entries.sort_by_key(|e| std::cmp::Reverse(e.0));
    let mut total = 0u64;
    for (i, (_, len, p)) in entries.iter().enumerate() {
        total += len;
        if i >= max_entries || total > max_bytes {
            let _ = std::fs::remove_file(p);
        }
    }
    Ok(())
}

/// Reads entry `file` and decodes it; an intact entry is marked recently used (for the
/// eviction order of [`store_entry`]), a damaged or foreign one is removed. `Err(true)`: the
/// entry was there but not trusted; `Err(false)`: there was none.
pub(crate) fn load_entry<T>(
    file: &Path,
    decode: impl FnOnce(&[u8]) -> Option<T>,
) -> Result<T, bool> {
    let Ok(bytes) = std::fs::read(file) else {
        return Err(false);
    };
    match decode(&bytes) {
        Some(v) => {
            let _ = std::fs::File::options()
                .append(true)
                .open(file)
                .and_then(|f| f.set_modified(std::time::SystemTime::now()));
            Ok(v)
        }
        None => {
            let _ = std::fs::remove_file(file);
            Err(true)
        }
    }
}

/// A writer that passes bytes on and folds them into the payload's CRC-32.
struct Hashing<'a> {
    out: &'a mut dyn Write,
    hash: crc32fast::Hasher,
}

impl Write for Hashing<'_> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.out.write(buf)?;
        self.hash.update(&buf[..n]);
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }
}

/// Writes the entry to `out` as it is encoded: the payload's length is known beforehand and
/// its checksum is folded in while it streams, so no copy of the grids is held in memory.
fn encode(key: &str, t: &Terrain, v: &ValleyMap, out: &mut dyn Write) -> std::io::Result<()> {
    let (w, h) = (t.width(), t.height());
    let (oe, on) = t.origin();
    let nd = &t.nodata;
    let src = t.source().map(|s| {
        let (g, (c0, r0), full, tr, origin, spacing) = s.parts();
        (
            g,
            json!({
                "w": g.width(), "h": g.height(), "c0": c0, "r0": r0, "full": [full.0, full.1],
                "transform": tr.0.map(b), "origin": [b(origin.0), b(origin.1)], "spacing": b(spacing),
            }),
        )
    });
    let (lo, hi) = t.reference_range();
    let header = json!({
        "key": key,
        "w": w, "h": h, "cell": b(t.cell_size()), "origin": [b(oe), b(on)],
        "crs": crs_text(t.crs()), "name": t.name,
        "nodata": [nd.source_nodata_cells, nd.void_regions, nd.filled_cells, nd.no_fly_cells,
                   nd.outside_cells, nd.implausible_cells],
        "envelope": [t.envelope.raised_nodes, b(t.envelope.max_raise_m)],
        "reference": [b(lo), b(hi)],
        "datum": t.vertical_datum,
        "method": v.method,
        "source": src.as_ref().map(|s| s.1.clone()),
    })
    .to_string();
    let cells = w * h;
    let src_cells = src.as_ref().map_or(0, |(g, _)| g.width() * g.height());
    let len = 8 + header.len() + 4 * cells + cells + 4 * cells + 4 * src_cells;
    out.write_all(MAGIC)?;
    out.write_all(&(len as u64).to_le_bytes())?;
    let mut p = Hashing {
        out,
        hash: crc32fast::Hasher::new(),
    };
    p.write_all(&(header.len() as u64).to_le_bytes())?;
    p.write_all(header.as_bytes())?;
    f32s(t.elevation(), &mut p)?;
    for i in 0..cells {
        p.write_all(&[u8::from(v.is_valley_index(i))])?;
    }
    f32s(&v.score(), &mut p)?;
    if let Some((g, _)) = &src {
        f32s(g, &mut p)?;
    }
    let hash = u64::from(p.hash.finalize());
    out.write_all(&hash.to_le_bytes())
}

/// The payload of a cache entry laid out as `magic · payload length (u64 LE) · payload ·
/// CRC-32 of the payload (u64 LE)` (this cache's and [`crate::visibility::cache`]'s format);
/// `None` for another magic, a length that does not match the entry's or a checksum that
/// does not match the payload.
pub(crate) fn entry_payload<'a>(b: &'a [u8], magic: &[u8; 8]) -> Option<&'a [u8]> {
    if b.len() < 24 || &b[..8] != magic {
        return None;
    }
    let n = usize::try_from(u64::from_le_bytes(b[8..16].try_into().ok()?)).ok()?;
    if b.len() != 16usize.checked_add(n)?.checked_add(8)? {
        return None;
    }
    let payload = &b[16..16 + n];
    if u64::from_le_bytes(b[16 + n..].try_into().ok()?) != u64::from(crc32fast::hash(payload)) {
        return None;
    }
    Some(payload)
}

/// The JSON header at the start of a payload (`header length (u64 LE) · JSON`) and the offset
/// of what follows it, when the header's `"key"` is `key`.
pub(crate) fn keyed_header(payload: &[u8], key: &str) -> Option<(Value, usize)> {
    let hn = usize::try_from(u64::from_le_bytes(payload.get(..8)?.try_into().ok()?)).ok()?;
    let end = 8usize.checked_add(hn)?;
    let header: Value = serde_json::from_slice(payload.get(8..end)?).ok()?;
    if header["key"].as_str()? != key {
        return None;
    }
    Some((header, end))
}

fn decode(b: &[u8], key: &str, source_crs: &Crs) -> Option<(Terrain, ValleyMap)> {
    let payload = entry_payload(b, MAGIC)?;
    let (header, hend) = keyed_header(payload, key)?;
    let us = |v: &Value| v.as_u64().and_then(|x| usize::try_from(x).ok());
    let (w, h) = (us(&header["w"])?, us(&header["h"])?);
    if (w as u64).checked_mul(h as u64)? > MAX_CELLS {
        return None;
    }
    let cells = w * h;
    let mut at = hend;
    let mut take = |len: usize| -> Option<&[u8]> {
        let s = payload.get(at..at.checked_add(len)?)?;
        at += len;
        Some(s)
    };
    let elevation = read_f32s(take(cells * 4)?, w, h)?;
    let mask = Grid::from_vec(w, h, take(cells)?.iter().map(|&x| x != 0).collect())?;
    let score = read_f32s(take(cells * 4)?, w, h)?;
    let crs = Crs::parse(header["crs"].as_str()?).ok()?;
    let origin = header["origin"].as_array()?;
    let mut t = Terrain::from_grid(
        elevation,
        fb(&header["cell"])?,
        fb(origin.first()?)?,
        fb(origin.get(1)?)?,
        crs.clone(),
        header["name"].as_str()?,
    )
    .ok()?;
    let nd: Vec<usize> = header["nodata"]
        .as_array()?
        .iter()
        .map(us)
        .collect::<Option<_>>()?;
    if nd.len() != 6 {
        return None;
    }
    t.nodata = NodataReport {
        source_nodata_cells: nd[0],
        void_regions: nd[1],
        filled_cells: nd[2],
        no_fly_cells: nd[3],
        outside_cells: nd[4],
        implausible_cells: nd[5],
    };
    let env = header["envelope"].as_array()?;
    t.envelope = crate::terrain::EnvelopeReport {
        raised_nodes: us(env.first()?)?,
        max_raise_m: fb(env.get(1)?)?,
    };
    let r = header["reference"].as_array()?;
    t.set_reference_range(Some((fb(r.first()?)?, fb(r.get(1)?)?)))
        .ok()?;
    t.vertical_datum = header["datum"].as_str().map(str::to_string);
    if let Some(s) = header["source"].as_object() {
        let (sw, sh) = (us(&s["w"])?, us(&s["h"])?);
        if (sw as u64).checked_mul(sh as u64)? > MAX_CELLS {
            return None;
        }
        let g = read_f32s(take(sw.checked_mul(sh)?.checked_mul(4)?)?, sw, sh)?;
        let full = s["full"].as_array()?;
        let tr: Vec<f64> = s["transform"]
            .as_array()?
            .iter()
            .map(fb)
            .collect::<Option<_>>()?;
        let o = s["origin"].as_array()?;
        t.set_source(SourceDem::new(
            g,
            (us(&s["c0"])?, us(&s["r0"])?),
            (us(full.first()?)?, us(full.get(1)?)?),
            GeoTransform([*tr.first()?, tr[1], tr[2], tr[3], tr[4], *tr.get(5)?]),
            source_crs,
            &crs,
            (fb(o.first()?)?, fb(o.get(1)?)?),
            fb(&s["spacing"])?,
        ));
    }
    if at != payload.len() {
        return None;
    }
    let v = ValleyMap::from_mask(&t, mask, score, header["method"].as_str()?);
    Some((t, v))
}
