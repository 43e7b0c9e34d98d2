//! Cloud-optimised GeoTIFFs over HTTP range requests (cargo feature `http`, on by default:
//! `ureq` without TLS is pure Rust; `https://` and `s3://` need the feature `https`, which
//! adds rustls and its `ring` crypto, a C/assembly build).
//!
//! The reader fetches the first [`RemoteOptions::first_range`] bytes (the COG layout puts the
//! IFD and every tag value there), then, for each window, only the byte ranges of the tiles it
//! needs, adjacent ranges merged into one request. Fetched tiles are kept in memory and, with a
//! cache folder, on disk (one file per tile, checksummed; a damaged or partial file is detected,
//! removed and fetched again). The cache is keyed by the URL, the file's length and its `ETag`
//! / `Last-Modified` (the first request is always made, so a changed file is never served
//! from the cache). Every request has a timeout; failures name the URL and the HTTP status.

use std::collections::BTreeMap;
use std::io::{Read, Seek, SeekFrom};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::Duration;

/// Options of remote sources.
#[derive(Debug, Clone, PartialEq)]
pub struct RemoteOptions {
    /// Folder of fetched tiles; `None`: memory only.
    pub cache_dir: Option<PathBuf>,
    /// Timeout of each request (s).
    pub timeout_s: f64,
    /// Bytes of the first request (the header and IFD).
    pub first_range: u64,
}

impl Default for RemoteOptions {
    fn default() -> Self {
        Self {
            cache_dir: None,
            timeout_s: 30.0,
            first_range: 64 << 10,
        }
    }
}

/// What a remote reader has fetched (shared, for tests and notes).
#[derive(Debug, Default)]
pub struct Traffic {
    /// HTTP requests made.
    pub requests: AtomicUsize,
    /// Body bytes received.
    pub bytes: AtomicU64,
    /// Tiles served from the disk cache.
    pub cache_hits: AtomicUsize,
}

/// `s3://bucket/key` as the public bucket's virtual-host URL; `http(s)://` as given.
pub fn resolve_url(s: &str) -> Result<String, String> {
    if let Some(rest) = s.strip_prefix("s3://") {
        let (bucket, key) = rest
            .split_once('/')
            .filter(|(b, k)| !b.is_empty() && !k.is_empty())
            .ok_or_else(|| format!("{s}: an S3 URL is s3://bucket/key"))?;
        if !bucket
            .chars()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-' || c == '.')
        {
            return Err(format!("{s}: '{bucket}' is not an S3 bucket name"));
        }
        return Ok(format!("https://{bucket}.s3.amazonaws.com/{key}"));
    }
    if s.starts_with("http://") || s.starts_with("https://") {
        return Ok(s.to_string());
    }
    Err(format!("{s}: not an http(s):// or s3:// URL"))
}

/// FNV-1a, 64 bit (cache keys and checksums; not for security).
fn fnv(bytes: &[u8]) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

const MAGIC: &[u8; 8] = b"TWTILE1\0";

/// A merged request: `[start, end)` and the tile ranges it holds.
type Merged = (u64, u64, Vec<(u64, u64)>);

/// A COG behind HTTP range requests, as `Read + Seek`.
pub struct HttpReader {
    url: String,
    len: u64,
    pos: u64,
    segs: BTreeMap<u64, Arc<Vec<u8>>>,
    agent: ureq::Agent,
    cache: Option<PathBuf>,
    first: u64,
    traffic: Arc<Traffic>,
    validator: Option<String>,
}

impl std::fmt::Debug for HttpReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HttpReader")
            .field("url", &self.url)
            .field("len", &self.len)
            .finish()
    }
}

fn other(msg: String) -> std::io::Error {
    std::io::Error::other(msg)
}

impl HttpReader {
    /// Opens `url` (already resolved): one request for the first bytes, which also gives the
    /// length and the validators of the cache key.
    pub fn open(url: &str, options: &RemoteOptions) -> std::io::Result<HttpReader> {
        if !(options.timeout_s.is_finite() && options.timeout_s > 0.0) {
            return Err(other(format!(
                "timeout {} s must be positive",
                options.timeout_s
            )));
        }
        if url.starts_with("https://") && !cfg!(feature = "https") {
            return Err(other(
                "https:// (and s3://) need the `https` cargo feature (rustls): build with \
                 `cargo build --release --features https`, or serve the COG over http://"
                    .into(),
            ));
        }
        let agent: ureq::Agent = ureq::Agent::config_builder()
            .timeout_global(Some(Duration::from_secs_f64(options.timeout_s)))
            .http_status_as_error(false)
            .build()
            .into();
        let mut r = HttpReader {
            url: url.to_string(),
            len: 0,
            pos: 0,
            segs: BTreeMap::new(),
            agent,
            cache: None,
            first: options.first_range.max(1024),
            traffic: Arc::new(Traffic::default()),
            validator: None,
        };
        let (body, total, validator) = r.get(0, r.first)?;
        r.len = total;
        r.segs.insert(0, Arc::new(body));
        r.validator = validator.clone();
        if let Some(dir) = &options.cache_dir {
            let key = format!(
                "{:016x}",
                fnv(format!("{url}\n{total}\n{}", validator.unwrap_or_default()).as_bytes())
            );
            let d = dir.join("cog").join(key);
            if std::fs::create_dir_all(&d).is_ok() {
                r.cache = Some(d);
            }
        }
        Ok(r)
    }

    /// The file's `ETag` (or `Last-Modified`), when the server sent one.
    pub fn validator(&self) -> Option<&str> {
        self.validator.as_deref()
    }

    /// The first bytes of the file.
    pub fn head(&self) -> &[u8] {
        self.segs.get(&0).map_or(&[][..], |b| b.as_slice())
    }

    /// What this reader fetched so far.
    pub fn traffic(&self) -> Arc<Traffic> {
        self.traffic.clone()
    }

    /// The file's length.
    pub fn len(&self) -> u64 {
        self.len
    }

    /// Whether the file is empty.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// One range request for `[start, end)`: the body, the file's total length and a validator
    /// (`ETag` or `Last-Modified`).
    fn get(&self, start: u64, end: u64) -> std::io::Result<(Vec<u8>, u64, Option<String>)> {
        let url = &self.url;
        self.traffic.requests.fetch_add(1, Ordering::Relaxed);
        let mut resp = self
            .agent
            .get(url)
            .header("Range", &format!("bytes={start}-{}", end - 1))
            .call()
            .map_err(|e| other(format!("request failed: {e}")))?;
        let status = resp.status().as_u16();
        let header = |name: &str| {
            resp.headers()
                .get(name)
                .and_then(|v| v.to_str().ok())
                .map(str::to_string)
        };
        let validator = header("etag").or_else(|| header("last-modified"));
        let want = end - start;
        let (total, expect) = match status {
            206 => {
                let cr = header("content-range")
                    .ok_or_else(|| other("HTTP 206 without a Content-Range header".into()))?;
                let (range, total) = cr
                    .trim()
                    .strip_prefix("bytes ")
                    .and_then(|r| r.split_once('/'))
                    .ok_or_else(|| other(format!("unreadable Content-Range '{cr}'")))?;
                let total: u64 = total
                    .trim()
                    .parse()
                    .map_err(|_| other(format!("Content-Range '{cr}' has no total length")))?;
                let (a, b) = range
                    .split_once('-')
                    .and_then(|(a, b)| {
                        Some((a.trim().parse::<u64>().ok()?, b.trim().parse::<u64>().ok()?))
                    })
                    .ok_or_else(|| other(format!("unreadable Content-Range '{cr}'")))?;
                if a != start || b < a || b >= total {
                    return Err(other(format!(
                        "asked for bytes {start}-{}, the server sent {cr}",
                        end - 1
                    )));
                }
                (total, b - a + 1)
            }
            200 => {
                // A server that ignores ranges: only acceptable when the file is no larger
                // than what was asked for.
                let n: u64 = header("content-length")
                    .and_then(|v| v.trim().parse().ok())
                    .ok_or_else(|| {
                        other("the server ignores Range requests (HTTP 200 without a length); a COG needs range requests".into())
                    })?;
                if start != 0 || n > want {
                    return Err(other(format!(
                        "the server ignores Range requests (HTTP 200 for bytes {start}-{}, {n} bytes); a COG needs range requests",
                        end - 1
                    )));
                }
                (n, n)
            }
            416 if start == 0 => (0, 0),
            s => {
                return Err(other(format!(
                    "HTTP {s}{}",
                    match s {
                        403 => " Forbidden (is the bucket public?)",
                        404 => " Not Found",
                        _ => "",
                    }
                )));
            }
        };
        let body = resp
            .body_mut()
            .with_config()
            .limit(expect.max(1))
            .read_to_vec()
            .map_err(|e| other(format!("reading the response: {e}")))?;
        if body.len() as u64 != expect {
            return Err(other(format!(
                "truncated response: {} of {expect} bytes",
                body.len()
            )));
        }
        self.traffic
            .bytes
            .fetch_add(body.len() as u64, Ordering::Relaxed);
        Ok((body, total, validator))
    }

    /// The segment holding `pos`.
    fn find(&self, pos: u64) -> Option<(u64, &Arc<Vec<u8>>)> {
        self.segs
            .range(..=pos)
            .next_back()
            .filter(|(s, b)| pos < **s + b.len() as u64)
            .map(|(s, b)| (*s, b))
    }

    /// Whether `[a, b)` is held in memory.
    fn covered(&self, a: u64, b: u64) -> bool {
        let mut p = a;
        while p < b {
            match self.find(p) {
                Some((s, seg)) => p = s + seg.len() as u64,
                None => return false,
            }
        }
        true
    }

    fn tile_file(&self, (o, n): (u64, u64)) -> Option<PathBuf> {
        self.cache.as_ref().map(|d| d.join(format!("{o}-{n}.tile")))
    }

    /// A tile from the disk cache, checked; a damaged file is removed.
    fn cached(&self, r: (u64, u64)) -> Option<Vec<u8>> {
        let p = self.tile_file(r)?;
        let b = std::fs::read(&p).ok()?;
        let n = r.1 as usize;
        let ok = b.len() == 8 + n + 8
            && &b[..8] == MAGIC
            && u64::from_le_bytes(b[8 + n..].try_into().ok()?) == fnv(&b[8..8 + n]);
        if !ok {
            let _ = std::fs::remove_file(&p);
            return None;
        }
        Some(b[8..8 + n].to_vec())
    }

    fn store(&self, r: (u64, u64), data: &[u8]) {
        if let Some(p) = self.tile_file(r) {
            let mut b = Vec::with_capacity(data.len() + 16);
            b.extend_from_slice(MAGIC);
            b.extend_from_slice(data);
            b.extend_from_slice(&fnv(data).to_le_bytes());
            // A cache that cannot be written only costs a later fetch.
            let _ = crate::atomic::write(&p, b);
        }
    }

    /// Fetches `[a, b)` in one request and keeps it.
    fn fetch(&mut self, a: u64, b: u64) -> std::io::Result<()> {
        let (body, total, _) = self.get(a, b)?;
        if total != self.len {
            return Err(other(format!(
                "the file changed while being read (length {} became {total})",
                self.len
            )));
        }
        self.segs.insert(a, Arc::new(body));
        Ok(())
    }
}

impl crate::dem::geotiff::Prefetch for HttpReader {
    fn prefetch(&mut self, ranges: &[(u64, u64)]) -> std::io::Result<()> {
        let mut need: Vec<(u64, u64)> = Vec::new();
        for &(o, n) in ranges {
            if n == 0 || o.saturating_add(n) > self.len || self.covered(o, o + n) {
                continue;
            }
            if let Some(d) = self.cached((o, n)) {
                self.traffic.cache_hits.fetch_add(1, Ordering::Relaxed);
                self.segs.insert(o, Arc::new(d));
                continue;
            }
            need.push((o, n));
        }
        need.sort_unstable();
        // Merge ranges that touch (or nearly: a gap under 4 KiB costs less than a request).
        let mut merged: Vec<Merged> = Vec::new();
        for (o, n) in need {
            match merged.last_mut() {
                Some((_, end, parts)) if o <= *end + 4096 => {
                    *end = (*end).max(o + n);
                    parts.push((o, n));
                }
                _ => merged.push((o, o + n, vec![(o, n)])),
            }
        }
        for (a, b, parts) in merged {
            self.fetch(a, b)?;
            let seg = self.segs.get(&a).cloned().expect("just fetched");
            for (o, n) in parts {
                let s = (o - a) as usize;
                self.store((o, n), &seg[s..s + n as usize]);
            }
        }
        Ok(())
    }
}

impl Read for HttpReader {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        if self.pos >= self.len || buf.is_empty() {
            return Ok(0);
        }
        if self.find(self.pos).is_none() {
            // Not prefetched (IFD values beyond the first range): a block from here.
            let end = (self.pos + self.first.max(buf.len() as u64)).min(self.len);
            // Up to the next held segment only.
            let end = self
                .segs
                .range(self.pos + 1..)
                .next()
                .map_or(end, |(s, _)| end.min(*s));
            self.fetch(self.pos, end)?;
        }
        let (s, seg) = self.find(self.pos).expect("held");
        let off = (self.pos - s) as usize;
        let n = buf.len().min(seg.len() - off);
        buf[..n].copy_from_slice(&seg[off..off + n]);
        self.pos += n as u64;
        Ok(n)
    }
}

impl Seek for HttpReader {
    fn seek(&mut self, to: SeekFrom) -> std::io::Result<u64> {
        let p = match to {
            SeekFrom::Start(p) => Some(p),
            SeekFrom::End(d) => self.len.checked_add_signed(d),
            SeekFrom::Current(d) => self.pos.checked_add_signed(d),
        };
        self.pos = p.ok_or_else(|| other("seek before the start".into()))?;
        Ok(self.pos)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn s3_urls_become_virtual_host_urls() {
        assert_eq!(
            resolve_url("s3://copernicus-dem-30m/a/b.tif").unwrap(),
            "https://copernicus-dem-30m.s3.amazonaws.com/a/b.tif"
        );
        assert!(resolve_url("s3://bucket").is_err());
        assert!(resolve_url("s3://Bad_Bucket/k").is_err());
        assert_eq!(resolve_url("http://h/x.tif").unwrap(), "http://h/x.tif");
        assert!(resolve_url("ftp://h/x").is_err());
    }

    #[test]
    fn checksums_differ() {
        assert_ne!(fnv(b"a"), fnv(b"b"));
    }
}
