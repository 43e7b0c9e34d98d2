//! The masking field cache: a corridor's masking fields kept on disk, so that a second plan
//! against the same threats in the same area skips the terrain between the threats and the
//! corridor and the sweeps (as the workspace cache, [`crate::source::cache`], skips the
//! corridor's own workspace and valley map).
//!
//! An entry is one field, keyed by everything its values depend on: the crate version, the
//! source's identity (every member's path, size and modification time, or the remote's
//! validators, and the `--crs`/`--z-unit` overrides), the terrain parameters, the corridor's
//! window, the window of terrain the fields were computed from, the threat's position, eye
//! height and range (as bits) and the sweep's parameters. The threat's name and objective weight
//! are not part of it: a hit is relabelled ([`MaskingField::relabelled`]). The key text is
//! stored in the entry and compared on reading (the file name is only its hash). The format is
//! the workspace cache's: a magic, the payload length, the payload (a JSON header, then the
//! field's values as little-endian `f32`) and a CRC-32 of the payload, written atomically
//! (temporary file, fsync, rename). A truncated, damaged or foreign entry is detected, removed
//! and recomputed — never trusted. At most [`MAX_ENTRIES`] entries and [`MAX_BYTES`] bytes are
//! kept, the least recently used dropped first.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde_json::{Value, json};

use super::{MaskingField, Refraction, Site};

/// Largest number of field entries kept.
pub const MAX_ENTRIES: usize = 256;

/// Largest total size of the field entries (bytes).
pub const MAX_BYTES: u64 = 1 << 30;

/// Format 01.
const MAGIC: &[u8; 8] = b"TWMFC01\0";

/// Extension of the entries.
const EXT: &str = "mf";

/// A folder of masking field entries.
#[derive(Debug, Clone)]
pub struct FieldCache {
    dir: PathBuf,
}

/// FNV-1a, 64 bit (file names; not for security).
fn fnv(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

fn b(v: f64) -> u64 {
    v.to_bits()
}

fn fb(v: &Value) -> Option<f64> {
    v.as_u64().map(f64::from_bits)
}

impl FieldCache {
    /// The cache in the folder `dir` itself.
    pub fn new(dir: &Path) -> FieldCache {
        FieldCache {
            dir: dir.to_path_buf(),
        }
    }

    /// The folder of the entries.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    fn file(&self, key: &str) -> PathBuf {
        self.dir.join(format!("{:016x}.{EXT}", fnv(key.as_bytes())))
    }

    /// The field stored under `key`, if present and intact (a damaged or foreign entry is
    /// removed).
    pub fn load(&self, key: &str) -> Option<MaskingField> {
        crate::source::cache::load_entry(&self.file(key), |b| decode(b, key)).ok()
    }

    /// Stores `field` under `key` (atomically), then trims the cache; a failure only costs a
    /// later recomputation.
    pub fn store(&self, key: &str, field: &MaskingField) -> std::io::Result<()> {
        crate::source::cache::store_entry(
            &self.dir,
            &self.file(key),
            (EXT, MAX_ENTRIES, MAX_BYTES),
            |w| encode(key, field, w),
        )
    }
}

/// Writes the entry: magic, payload length, payload (header length, JSON header, values),
/// CRC-32 of the payload.
fn encode(key: &str, f: &MaskingField, out: &mut dyn Write) -> std::io::Result<()> {
    let (site, refraction, rays, bx, data, cell, grid) = f.parts();
    let header = json!({
        "key": key,
        "site": {
            "name": site.name,
            "x": b(site.x), "y": b(site.y), "ground": b(site.ground_m), "eye": b(site.eye_m),
            "range": b(site.range_m), "weight": b(site.weight),
        },
        "k": b(refraction.k),
        "rays": rays,
        "box": bx,
        "cell": b(cell),
        "grid": [grid.0, grid.1],
    })
    .to_string();
    let mut payload = Vec::with_capacity(8 + header.len() + 4 * data.len());
    payload.extend_from_slice(&(header.len() as u64).to_le_bytes());
    payload.extend_from_slice(header.as_bytes());
    for v in data {
        payload.extend_from_slice(&v.to_le_bytes());
    }
    out.write_all(MAGIC)?;
    out.write_all(&(payload.len() as u64).to_le_bytes())?;
    out.write_all(&payload)?;
    out.write_all(&u64::from(crc32fast::hash(&payload)).to_le_bytes())
}

fn decode(bytes: &[u8], key: &str) -> Option<MaskingField> {
    let payload = crate::source::cache::entry_payload(bytes, MAGIC)?;
    let (header, end) = crate::source::cache::keyed_header(payload, key)?;
    let us = |v: &Value| v.as_u64().and_then(|x| usize::try_from(x).ok());
    let s = &header["site"];
    let site = Site {
        name: s["name"].as_str()?.to_string(),
        x: fb(&s["x"])?,
        y: fb(&s["y"])?,
        ground_m: fb(&s["ground"])?,
        eye_m: fb(&s["eye"])?,
        range_m: fb(&s["range"])?,
        weight: fb(&s["weight"])?,
    };
    let bx: Vec<usize> = header["box"]
        .as_array()?
        .iter()
        .map(us)
        .collect::<Option<_>>()?;
    let grid = header["grid"].as_array()?;
    let values = payload.get(end..)?;
    if values.len() % 4 != 0 {
        return None;
    }
    let data: Vec<f32> = values
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    MaskingField::from_parts(
        site,
        Refraction {
            k: fb(&header["k"])?,
        },
        us(&header["rays"])?,
        [*bx.first()?, *bx.get(1)?, *bx.get(2)?, *bx.get(3)?],
        data,
        fb(&header["cell"])?,
        (us(grid.first()?)?, us(grid.get(1)?)?),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::terrain::Terrain;
    use crate::visibility::SweepParams;

    fn field() -> MaskingField {
        let t = Terrain::from_fn(30, 24, 50.0, "hills", |x, y| {
            200.0 + 60.0 * (x / 170.0).sin() * (y / 130.0).cos()
        })
        .unwrap();
        let site = Site::new(&t, "radar", 600.0, 500.0, 10.0, 900.0, 2.0).unwrap();
        MaskingField::compute(&t, &site, &SweepParams::default()).unwrap()
    }

    #[test]
    fn a_stored_field_comes_back_bit_for_bit_and_damage_is_never_trusted() {
        let dir = tempfile::tempdir().unwrap();
        let cache = FieldCache::new(dir.path());
        let f = field();
        assert!(cache.load("k1").is_none());
        cache.store("k1", &f).unwrap();
        let g = cache.load("k1").expect("hit");
        assert_eq!(g.site(), f.site());
        assert_eq!(g.cell_box(), f.cell_box());
        assert_eq!(g.grid_size(), f.grid_size());
        assert_eq!(g.identity(), f.identity());
        let (gw, gh) = f.grid_size();
        for r in 0..gh {
            for c in 0..gw {
                assert_eq!(g.at_cell(c, r).to_bits(), f.at_cell(c, r).to_bits());
            }
        }
        // Another key under the same file name (a hash collision, or a foreign entry): not
        // served, and removed.
        let path = cache.file("k1");
        std::fs::copy(&path, cache.file("k2")).unwrap();
        assert!(cache.load("k2").is_none());
        assert!(!cache.file("k2").exists());
        // A flipped byte and a truncated entry: removed, not served.
        let mut bytes = std::fs::read(&path).unwrap();
        let mid = bytes.len() / 2;
        bytes[mid] ^= 0x40;
        std::fs::write(&path, &bytes).unwrap();
        assert!(cache.load("k1").is_none());
        assert!(!path.exists());
        cache.store("k1", &f).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 3]).unwrap();
        assert!(cache.load("k1").is_none());
        assert!(!path.exists());
    }
}
