//! Sources: one DEM file, several files, a folder of DEMs or a GDAL VRT mosaic, behind one
//! [`Source`] type that reads only the files (and, for GeoTIFF, only the strips or tiles) the
//! requested window needs.
//!
//! # The virtual raster
//! A source is one north-up raster, the *virtual raster*, in one CRS:
//! * **one file**: that file's grid exactly (any geotransform);
//! * **a VRT**: the VRT's size, `GeoTransform` and `SRS`; its sources are painted in order
//!   through their `SrcRect` → `DstRect` (nearest, or bilinear with `resampling="bilinear"`),
//!   later sources over earlier ones, nodata transparent, as GDAL does;
//! * **several files or a folder** (every `.tif`/`.tiff`/`.hgt`/`.asc`/`.npz` in it, sorted by
//!   name, not recursive): the mosaic `gdalbuildvrt -resolution highest` would make, in the CRS
//!   most members share (ties: the first), on the grid of the finest member in it, covering
//!   the union of the members. A member on that grid (same CRS, same pixel size, whole-pixel
//!   offset) is copied sample for sample; a member of another resolution is resampled
//!   bilinearly; a member in another CRS is reprojected (virtual cell centre → lon/lat →
//!   member CRS → member pixel, bilinear). A member whose CRS cannot be transformed is an
//!   error naming it.
//!
//! Adjacent SRTM tiles share their edge rows and columns (both hold the samples on the degree
//! line); on the virtual grid they fall on the same cells, and whichever is painted last wins —
//! the values are equal (tested).
//!
//! # Laziness
//! Opening a source reads only headers (GeoTIFF: the first IFD; `.hgt`: the name and size;
//! ESRI ASCII and `.npz` are small formats and are decoded when first needed).
//! [`Source::read_window`] opens only the members whose footprint meets the window and, for a
//! GeoTIFF, decodes only the strips or tiles that meet it; decoded members of other formats
//! are kept for the next window.
//!
//! # The reference range
//! The objective's reference range ([`crate::terrain::Terrain::reference_range`]) is that of
//! the *whole* source, so a corridor and a whole-area run agree and the route does not depend
//! on how the source is split. It is the range of the plausible values every member
//! contributes; finding it reads each member once (the range per member is then kept for the
//! rest of the process).

pub mod cache;
pub mod cog;
#[cfg(feature = "http")]
pub mod remote;
pub mod vrt;

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use crate::dem::{self, Dem, DemError, DemFormat, MAX_CELLS, OpenOptions};
use crate::grid::{Crs, GeoTransform, Grid, PixelIs};
use crate::progress::Progress;
use crate::terrain::build::{CellWindow, Frame, Part, TerrainParams};
use crate::terrain::nodata::is_plausible;
use crate::terrain::{Terrain, TerrainError};

/// Largest number of members of one source.
pub const MAX_MEMBERS: usize = 100_000;

/// Largest virtual raster, in cells (only windows of it are ever allocated).
pub const MAX_VIRTUAL_CELLS: f64 = 1e12;

/// Extensions a folder's DEMs are found by.
pub const FOLDER_EXTENSIONS: [&str; 6] = ["tif", "tiff", "hgt", "asc", "npz", "vrt"];

/// How a member's pixels land on the virtual raster.
#[derive(Debug, Clone)]
enum Place {
    /// `src` rectangle of the member onto `dst` rectangle of the virtual raster
    /// (`[x_off, y_off, x_size, y_size]`); nearest unless bilinear.
    Rect {
        src: [f64; 4],
        dst: [f64; 4],
        bilinear: bool,
    },
    /// Another CRS: reprojected per virtual cell, bilinear.
    Warp,
}

#[derive(Debug)]
struct Member {
    path: PathBuf,
    format: DemFormat,
    width: usize,
    height: usize,
    transform: GeoTransform,
    crs: Crs,
    place: Place,
    /// Source values equal to this are transparent (VRT `NODATA`).
    nodata: Option<f64>,
    /// `value · scale + offset` (VRT `ScaleRatio`/`ScaleOffset`).
    scale: (f64, f64),
    /// Virtual pixel bounding box `(c0, r0, c1, r1)` of the member's footprint.
    bbox: (usize, usize, usize, usize),
    /// The whole member, once decoded (formats without windowed reading).
    decoded: Mutex<Option<Arc<Dem>>>,
    /// The range of its plausible values, once known.
    range: Mutex<Option<Option<(f32, f32)>>>,
    /// Metres per stored unit (GeoTIFF windows; whole decodes convert already).
    unit: f64,
    /// A COG over HTTP, read tile by tile.
    #[cfg(feature = "http")]
    remote: Option<Mutex<crate::dem::geotiff::TiffFile<remote::HttpReader>>>,
}

/// A DEM source: one file, several files, a folder or a VRT (see the [module docs](self)).
#[derive(Debug)]
pub struct Source {
    label: String,
    path: PathBuf,
    width: usize,
    height: usize,
    transform: GeoTransform,
    crs: Crs,
    nodata: Option<f64>,
    pixel_is: PixelIs,
    format: DemFormat,
    datum: Option<String>,
    vertical: Option<crate::dem::Vertical>,
    members: Vec<Member>,
    options: OpenOptions,
    reads: std::sync::atomic::AtomicUsize,
    #[cfg(feature = "http")]
    traffic: Option<Arc<remote::Traffic>>,
    /// Identity of a remote member (URL, length, validator) for cache keys.
    remote_identity: Option<String>,
    ws_cache: Option<cache::WorkspaceCache>,
    /// Workspace cache hits, misses and damaged entries rebuilt.
    ws_stats: [std::sync::atomic::AtomicUsize; 3],
}

/// How remote sources are read.
#[derive(Debug, Clone, PartialEq)]
pub struct SourceOptions {
    /// Cache folder: fetched COG tiles and corridor workspaces (`None`: no cache).
    pub cache_dir: Option<PathBuf>,
    /// Timeout of each HTTP request (s).
    pub http_timeout_s: f64,
}

impl Default for SourceOptions {
    fn default() -> Self {
        Self {
            cache_dir: None,
            http_timeout_s: 30.0,
        }
    }
}

fn corrupt(path: &Path, reason: impl Into<String>) -> DemError {
    DemError::Corrupt {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

fn io(path: &Path, source: std::io::Error) -> DemError {
    DemError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// What a member's header says.
struct Header {
    format: DemFormat,
    width: usize,
    height: usize,
    transform: GeoTransform,
    crs: Crs,
    nodata: Option<f64>,
    pixel_is: PixelIs,
    unit: f64,
    datum: Option<String>,
    vertical: crate::dem::Vertical,
    decoded: Option<Dem>,
}

/// Reads a member's header: GeoTIFF's first IFD, `.hgt` by name and size; other formats are
/// decoded whole (they are small).
fn header(path: &Path, options: &OpenOptions) -> Result<Header, DemError> {
    let meta = std::fs::metadata(path).map_err(|e| io(path, e))?;
    if !meta.is_file() {
        return Err(corrupt(
            path,
            if meta.is_dir() {
                "is a directory inside a source; folders are not read recursively"
            } else {
                "is not a regular file"
            },
        ));
    }
    let mut head = vec![0u8; 64 << 10];
    let n = {
        use std::io::Read;
        let mut f = std::fs::File::open(path).map_err(|e| io(path, e))?;
        let mut n = 0;
        while n < head.len() {
            let k = f.read(&mut head[n..]).map_err(|e| io(path, e))?;
            if k == 0 {
                break;
            }
            n += k;
        }
        n
    };
    head.truncate(n);
    if head.is_empty() {
        return Err(DemError::Empty {
            path: path.to_path_buf(),
        });
    }
    let format = crate::dem::read::detect(path, &head).ok_or_else(|| DemError::UnknownFormat {
        path: path.to_path_buf(),
        detail: format!("first bytes {:02x?}", &head[..head.len().min(8)]),
    })?;
    let declared = crate::dem::vertical::probe(path, format);
    let vertical = crate::dem::vertical::resolve(&declared, options.z_unit);
    if format == DemFormat::GeoTiff {
        let tif = crate::dem::geotiff::open_file(path)?;
        let info = &tif.info;
        let crs = match (&options.crs, &info.file_crs) {
            (Some(c), _) => c.clone(),
            (None, crate::dem::read::FileCrs::Known(c))
            | (None, crate::dem::read::FileCrs::Assumed(c, _)) => c.clone(),
            (None, crate::dem::read::FileCrs::Absent) => {
                return Err(DemError::MissingCrs {
                    path: path.to_path_buf(),
                });
            }
            (None, crate::dem::read::FileCrs::Unresolved(e)) => {
                return Err(corrupt(path, e.to_string()));
            }
        };
        return Ok(Header {
            format,
            width: info.width as usize,
            height: info.height as usize,
            transform: info.transform,
            crs,
            nodata: info.nodata,
            pixel_is: info.pixel_is,
            unit: vertical.unit.metres(),
            datum: vertical.datum.clone(),
            vertical,
            decoded: None,
        });
    }
    if format == DemFormat::Hgt {
        let n = match meta.len() {
            2_884_802 => 1201usize,
            25_934_402 => 3601usize,
            _ => {
                // The reader's message.
                let dem = dem::open_full(path, options)?;
                let _ = dem;
                return Err(corrupt(path, "unreadable .hgt"));
            }
        };
        let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("");
        let (lat0, lon0) = crate::dem::hgt::parse_name(stem).ok_or_else(|| {
            corrupt(
                path,
                format!(
                    "SRTM .hgt file name '{stem}' does not name its SW corner like N57E011 or S33W070"
                ),
            )
        })?;
        let step = 1.0 / (n - 1) as f64;
        return Ok(Header {
            format,
            width: n,
            height: n,
            transform: GeoTransform::north_up(
                lon0 as f64 - step / 2.0,
                lat0 as f64 + 1.0 + step / 2.0,
                step,
                step,
            ),
            crs: options.crs.clone().unwrap_or_else(Crs::wgs84),
            nodata: Some(f64::from(crate::dem::hgt::VOID)),
            pixel_is: PixelIs::Point,
            unit: 1.0,
            datum: vertical.datum.clone(),
            vertical,
            decoded: None,
        });
    }
    let (d, _, v) = dem::open_full(path, options)?;
    Ok(Header {
        format,
        width: d.elevation.width(),
        height: d.elevation.height(),
        transform: d.transform,
        crs: d.crs.clone().ok_or_else(|| DemError::MissingCrs {
            path: path.to_path_buf(),
        })?,
        nodata: d.nodata,
        pixel_is: d.pixel_is,
        unit: 1.0,
        datum: v.datum.clone(),
        vertical: v,
        decoded: Some(d),
    })
}

/// The platform cache folder for thalweg: `$XDG_CACHE_HOME/thalweg` or `~/.cache/thalweg`
/// (Linux and other Unix), `~/Library/Caches/thalweg` (macOS), `%LOCALAPPDATA%\thalweg`
/// (Windows); `None` when the environment names no home.
pub fn default_cache_dir() -> Option<PathBuf> {
    let env = |k: &str| {
        std::env::var_os(k)
            .filter(|v| !v.is_empty())
            .map(PathBuf::from)
    };
    if cfg!(windows) {
        return env("LOCALAPPDATA").map(|p| p.join("thalweg"));
    }
    if cfg!(target_os = "macos") {
        return env("HOME").map(|p| p.join("Library/Caches/thalweg"));
    }
    env("XDG_CACHE_HOME")
        .filter(|p| p.is_absolute())
        .or_else(|| env("HOME").map(|h| h.join(".cache")))
        .map(|p| p.join("thalweg"))
}

/// Is `s` a URL (`http://`, `https://`, `s3://`)?
pub fn is_url(s: &Path) -> bool {
    let s = s.to_string_lossy();
    s.starts_with("http://") || s.starts_with("https://") || s.starts_with("s3://")
}

impl Source {
    /// Opens a source from the command line's inputs: one file, several files, a folder or a
    /// `.vrt`. Only headers are read.
    pub fn open(inputs: &[PathBuf], options: &OpenOptions) -> Result<Source, DemError> {
        Self::open_with(inputs, options, &SourceOptions::default())
    }

    /// [`Source::open`], also taking one URL of a COG (`http(s)://`, `s3://bucket/key`) read
    /// by range requests with `remote`'s cache and timeout.
    pub fn open_with(
        inputs: &[PathBuf],
        options: &OpenOptions,
        remote: &SourceOptions,
    ) -> Result<Source, DemError> {
        let mut s = Self::open_inner(inputs, options, remote)?;
        s.ws_cache = remote.cache_dir.as_deref().map(cache::WorkspaceCache::new);
        Ok(s)
    }

    fn open_inner(
        inputs: &[PathBuf],
        options: &OpenOptions,
        remote: &SourceOptions,
    ) -> Result<Source, DemError> {
        let Some(first) = inputs.first() else {
            return Err(corrupt(Path::new(""), "no DEM given"));
        };
        if let Some(u) = inputs.iter().find(|p| is_url(p)) {
            if inputs.len() > 1 {
                return Err(corrupt(u, "a URL must be given alone (one COG per source)"));
            }
            return Self::remote(u, options, remote);
        }
        let is_vrt = |p: &Path| {
            p.extension()
                .and_then(|e| e.to_str())
                .is_some_and(|e| e.eq_ignore_ascii_case("vrt"))
        };
        if inputs.len() == 1 && first.is_dir() {
            let mut files: Vec<PathBuf> = std::fs::read_dir(first)
                .map_err(|e| io(first, e))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    p.is_file()
                        && p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                            FOLDER_EXTENSIONS[..5]
                                .iter()
                                .any(|x| e.eq_ignore_ascii_case(x))
                        })
                })
                .collect();
            files.sort();
            if files.is_empty() {
                return Err(corrupt(
                    first,
                    "is a folder holding no DEM (no .tif, .tiff, .hgt, .asc or .npz file in it)",
                ));
            }
            return Self::mosaic(first, &files, options);
        }
        if inputs.len() == 1 && is_vrt(first) {
            return Self::from_vrt(first, options);
        }
        for p in inputs {
            if p.is_dir() {
                return Err(corrupt(
                    p,
                    "is a folder; give a folder alone, or several files",
                ));
            }
            if is_vrt(p) && inputs.len() > 1 {
                return Err(corrupt(p, "a VRT must be given alone"));
            }
        }
        Self::mosaic(first, inputs, options)
    }

    #[cfg(not(feature = "http"))]
    fn remote(u: &Path, _: &OpenOptions, _: &SourceOptions) -> Result<Source, DemError> {
        Err(corrupt(
            u,
            "this build has no HTTP client: rebuild with the `http` cargo feature (on by default)",
        ))
    }

    #[cfg(feature = "http")]
    fn remote(input: &Path, options: &OpenOptions, so: &SourceOptions) -> Result<Source, DemError> {
        let path = input.to_path_buf();
        let url = remote::resolve_url(&input.to_string_lossy()).map_err(|e| corrupt(&path, e))?;
        let ro = remote::RemoteOptions {
            cache_dir: so.cache_dir.clone(),
            timeout_s: so.http_timeout_s,
            ..remote::RemoteOptions::default()
        };
        let reader = remote::HttpReader::open(&url, &ro).map_err(|source| DemError::Io {
            path: path.clone(),
            source,
        })?;
        let head = reader.head();
        if head.len() < 4 || !(head.starts_with(b"II") || head.starts_with(b"MM")) {
            return Err(DemError::UnknownFormat {
                path,
                detail: format!(
                    "first bytes {:02x?}; a URL must be a (cloud-optimised) GeoTIFF",
                    &head[..head.len().min(8)]
                ),
            });
        }
        crate::dem::geotiff::precheck(&path, head)?;
        let len = reader.len();
        let traffic = reader.traffic();
        let identity = format!(
            "{url} {len} {}",
            reader.validator().unwrap_or("(no validator)")
        );
        let tif = crate::dem::geotiff::open_reader(&path, reader, len)?;
        let info = &tif.info;
        let crs = match (&options.crs, &info.file_crs) {
            (Some(c), _) => c.clone(),
            (None, crate::dem::read::FileCrs::Known(c))
            | (None, crate::dem::read::FileCrs::Assumed(c, _)) => c.clone(),
            (None, crate::dem::read::FileCrs::Absent) => {
                return Err(DemError::MissingCrs { path });
            }
            (None, crate::dem::read::FileCrs::Unresolved(e)) => {
                return Err(corrupt(&path, e.to_string()));
            }
        };
        let unit = options.z_unit.map_or(1.0, |u| u.metres());
        let (w, h) = (info.width as usize, info.height as usize);
        let range = info
            .stats
            .map(|(lo, hi)| Some(((lo * unit) as f32, (hi * unit) as f32)));
        let (transform, nodata, pixel_is) = (info.transform, info.nodata, info.pixel_is);
        let m = Member {
            path: path.clone(),
            format: DemFormat::GeoTiff,
            width: w,
            height: h,
            transform,
            crs: crs.clone(),
            place: Place::Rect {
                src: [0.0, 0.0, w as f64, h as f64],
                dst: [0.0, 0.0, w as f64, h as f64],
                bilinear: false,
            },
            nodata: None,
            scale: (1.0, 0.0),
            bbox: (0, 0, w, h),
            decoded: Mutex::new(None),
            range: Mutex::new(range),
            unit,
            remote: Some(Mutex::new(tif)),
        };
        Ok(Source {
            label: url,
            path,
            width: w,
            height: h,
            transform,
            crs,
            nodata,
            pixel_is,
            format: DemFormat::GeoTiff,
            datum: None,
            vertical: None,
            members: vec![m],
            options: options.clone(),
            reads: Default::default(),
            traffic: Some(traffic),
            remote_identity: Some(identity),
            ws_cache: None,
            ws_stats: Default::default(),
        })
    }

    /// For a COG over HTTP: the requests made, the bytes received and the tiles served from the
    /// disk cache so far.
    #[cfg(feature = "http")]
    pub fn http_traffic(&self) -> Option<(usize, u64, usize)> {
        use std::sync::atomic::Ordering::Relaxed;
        self.traffic.as_ref().map(|t| {
            (
                t.requests.load(Relaxed),
                t.bytes.load(Relaxed),
                t.cache_hits.load(Relaxed),
            )
        })
    }

    fn mosaic(label: &Path, files: &[PathBuf], options: &OpenOptions) -> Result<Source, DemError> {
        if files.len() > MAX_MEMBERS {
            return Err(corrupt(
                label,
                format!("{} files, beyond the limit of {MAX_MEMBERS}", files.len()),
            ));
        }
        let headers: Vec<(PathBuf, Header)> = files
            .iter()
            .map(|p| header(p, options).map(|h| (p.clone(), h)))
            .collect::<Result<_, _>>()?;
        // The CRS most members share (ties: the first).
        let mut best = 0;
        let mut best_n = 0;
        for (i, (_, h)) in headers.iter().enumerate() {
            let n = headers.iter().filter(|(_, o)| o.crs == h.crs).count();
            if n > best_n {
                best = i;
                best_n = n;
            }
        }
        let crs = headers[best].1.crs.clone();
        if headers.len() == 1 {
            let (p, h) = headers.into_iter().next().expect("one");
            let (w, hh, t) = (h.width, h.height, h.transform);
            let m = Member {
                path: p.clone(),
                format: h.format,
                width: w,
                height: hh,
                transform: t,
                crs: h.crs.clone(),
                place: Place::Rect {
                    src: [0.0, 0.0, w as f64, hh as f64],
                    dst: [0.0, 0.0, w as f64, hh as f64],
                    bilinear: false,
                },
                nodata: None,
                scale: (1.0, 0.0),
                bbox: (0, 0, w, hh),
                decoded: Mutex::new(h.decoded.map(Arc::new)),
                range: Mutex::new(None),
                unit: h.unit,
                #[cfg(feature = "http")]
                remote: None,
            };
            return Ok(Source {
                label: p.display().to_string(),
                path: p,
                width: w,
                height: hh,
                transform: t,
                crs,
                nodata: h.nodata,
                pixel_is: h.pixel_is,
                format: h.format,
                datum: h.datum,
                vertical: Some(h.vertical),
                members: vec![m],
                options: options.clone(),
                reads: Default::default(),
                #[cfg(feature = "http")]
                traffic: None,
                remote_identity: None,
                ws_cache: None,
                ws_stats: Default::default(),
            });
        }
        // The finest member in that CRS gives the grid.
        let finest = headers
            .iter()
            .enumerate()
            .filter(|(_, (_, h))| h.crs == crs && h.transform.is_north_up())
            .min_by(|a, b| {
                let pa = a.1.1.transform.pixel_size();
                let pb = b.1.1.transform.pixel_size();
                (pa.0 * pa.1).total_cmp(&(pb.0 * pb.1))
            })
            .map(|(i, _)| i)
            .ok_or_else(|| {
                corrupt(
                    &headers[best].0,
                    "a mosaic needs north-up members (a rotated geotransform is only read alone)",
                )
            })?;
        let rt = headers[finest].1.transform;
        let (dx, dy) = rt.pixel_size();
        // Each member's bounds in the mosaic CRS.
        let mut bounds = Vec::with_capacity(headers.len());
        for (p, h) in &headers {
            let b = h.transform.bounds(h.width, h.height);
            let b = if h.crs == crs {
                b
            } else {
                let mut pts = Vec::new();
                for k in 0..=32 {
                    let t = k as f64 / 32.0;
                    for (x, y) in [
                        (b.0 + t * (b.2 - b.0), b.1),
                        (b.0 + t * (b.2 - b.0), b.3),
                        (b.0, b.1 + t * (b.3 - b.1)),
                        (b.2, b.1 + t * (b.3 - b.1)),
                    ] {
                        let q = h
                            .crs
                            .to_lonlat(x, y)
                            .and_then(|(lo, la)| crs.from_lonlat(lo, la))
                            .map_err(|e| {
                                corrupt(
                                    p,
                                    format!(
                                        "cannot reproject its CRS {} into the mosaic's {crs}: {e}",
                                        h.crs
                                    ),
                                )
                            })?;
                        pts.push(q);
                    }
                }
                let mut r = (
                    f64::INFINITY,
                    f64::INFINITY,
                    f64::NEG_INFINITY,
                    f64::NEG_INFINITY,
                );
                for (x, y) in pts {
                    if !(x.is_finite() && y.is_finite()) {
                        return Err(corrupt(
                            p,
                            format!("its footprint does not map into the mosaic's CRS {crs}"),
                        ));
                    }
                    r = (r.0.min(x), r.1.min(y), r.2.max(x), r.3.max(y));
                }
                r
            };
            bounds.push(b);
        }
        let min_x = bounds.iter().map(|b| b.0).fold(f64::INFINITY, f64::min);
        let max_x = bounds.iter().map(|b| b.2).fold(f64::NEG_INFINITY, f64::max);
        let min_y = bounds.iter().map(|b| b.1).fold(f64::INFINITY, f64::min);
        let max_y = bounds.iter().map(|b| b.3).fold(f64::NEG_INFINITY, f64::max);
        // Origin on the finest member's lattice; a member's own corner when it is that one (so
        // a mosaic of pieces of one file has that file's transform to the bit).
        let kx = ((min_x - rt.0[0]) / dx + 1e-6).floor();
        let ky = ((rt.0[3] - max_y) / dy + 1e-6).floor();
        let mut x0 = rt.0[0] + kx * dx;
        let mut y0 = rt.0[3] - ky * dy;
        for (_, h) in &headers {
            if h.crs == crs && h.transform.is_north_up() {
                if (h.transform.0[0] - x0).abs() < 1e-6 * dx {
                    x0 = h.transform.0[0];
                }
                if (h.transform.0[3] - y0).abs() < 1e-6 * dy {
                    y0 = h.transform.0[3];
                }
            }
        }
        let width = ((max_x - x0) / dx - 1e-6).ceil().max(1.0);
        let height = ((y0 - min_y) / dy - 1e-6).ceil().max(1.0);
        if width * height > MAX_VIRTUAL_CELLS {
            return Err(corrupt(
                label,
                format!(
                    "the mosaic would be {width} x {height} cells, beyond {MAX_VIRTUAL_CELLS:e}"
                ),
            ));
        }
        let (width, height) = (width as usize, height as usize);
        let transform = GeoTransform::north_up(x0, y0, dx, dy);
        let mut members = Vec::with_capacity(headers.len());
        let mut datum = None;
        let mut formats = Vec::new();
        for ((p, h), b) in headers.into_iter().zip(bounds) {
            let t = h.transform;
            let (mdx, mdy) = t.pixel_size();
            let same_grid = h.crs == crs
                && t.is_north_up()
                && (mdx - dx).abs() <= 1e-9 * dx
                && (mdy - dy).abs() <= 1e-9 * dy;
            let place = if h.crs != crs || !t.is_north_up() {
                Place::Warp
            } else {
                let ox = (t.0[0] - x0) / dx;
                let oy = (y0 - t.0[3]) / dy;
                let aligned =
                    same_grid && (ox - ox.round()).abs() < 1e-6 && (oy - oy.round()).abs() < 1e-6;
                let (ox, oy) = if aligned {
                    (ox.round(), oy.round())
                } else {
                    (ox, oy)
                };
                Place::Rect {
                    src: [0.0, 0.0, h.width as f64, h.height as f64],
                    dst: [
                        ox,
                        oy,
                        h.width as f64 * mdx / dx,
                        h.height as f64 * mdy / dy,
                    ],
                    bilinear: !aligned,
                }
            };
            let bbox = match &place {
                Place::Rect { dst, .. } => (
                    (dst[0] + 1e-9).floor().clamp(0.0, width as f64) as usize,
                    (dst[1] + 1e-9).floor().clamp(0.0, height as f64) as usize,
                    (dst[0] + dst[2] - 1e-9).ceil().clamp(0.0, width as f64) as usize,
                    (dst[1] + dst[3] - 1e-9).ceil().clamp(0.0, height as f64) as usize,
                ),
                Place::Warp => (
                    ((b.0 - x0) / dx - 1e-6).floor().clamp(0.0, width as f64) as usize,
                    ((y0 - b.3) / dy - 1e-6).floor().clamp(0.0, height as f64) as usize,
                    ((b.2 - x0) / dx + 1e-6).ceil().clamp(0.0, width as f64) as usize,
                    ((y0 - b.1) / dy + 1e-6).ceil().clamp(0.0, height as f64) as usize,
                ),
            };
            if datum.is_none() {
                datum = h.datum.clone();
            }
            formats.push(h.format);
            members.push(Member {
                path: p,
                format: h.format,
                width: h.width,
                height: h.height,
                transform: t,
                crs: h.crs,
                place,
                nodata: None,
                scale: (1.0, 0.0),
                bbox,
                decoded: Mutex::new(h.decoded.map(Arc::new)),
                range: Mutex::new(None),
                unit: h.unit,
                #[cfg(feature = "http")]
                remote: None,
            });
        }
        let format = if formats.iter().all(|&f| f == formats[0]) {
            formats[0]
        } else {
            DemFormat::GeoTiff
        };
        Ok(Source {
            label: format!("{} ({} files)", label.display(), members.len()),
            path: label.to_path_buf(),
            width,
            height,
            transform,
            crs,
            nodata: None,
            pixel_is: PixelIs::Area,
            format,
            datum,
            vertical: None,
            members,
            options: options.clone(),
            reads: Default::default(),
            #[cfg(feature = "http")]
            traffic: None,
            remote_identity: None,
            ws_cache: None,
            ws_stats: Default::default(),
        })
    }

    fn from_vrt(path: &Path, options: &OpenOptions) -> Result<Source, DemError> {
        let meta = std::fs::metadata(path).map_err(|e| io(path, e))?;
        if meta.len() > vrt::MAX_VRT_BYTES {
            return Err(corrupt(
                path,
                format!(
                    "is {} bytes, beyond the VRT limit of {}",
                    meta.len(),
                    vrt::MAX_VRT_BYTES
                ),
            ));
        }
        let text = std::fs::read_to_string(path).map_err(|e| io(path, e))?;
        let v = vrt::parse(path, &text)?;
        if (v.width as f64) * (v.height as f64) > MAX_VIRTUAL_CELLS {
            return Err(corrupt(
                path,
                format!(
                    "declares {} x {} cells, beyond {MAX_VIRTUAL_CELLS:e}",
                    v.width, v.height
                ),
            ));
        }
        let crs = match (&options.crs, &v.crs) {
            (Some(c), _) => c.clone(),
            (None, Some(c)) => c.clone(),
            (None, None) => {
                return Err(DemError::MissingCrs {
                    path: path.to_path_buf(),
                });
            }
        };
        // The VRT's CRS is every source's (GDAL does not reproject SimpleSources).
        let member_options = OpenOptions {
            crs: Some(crs.clone()),
            z_unit: options.z_unit,
        };
        let mut members = Vec::with_capacity(v.sources.len());
        let mut datum = None;
        for s in &v.sources {
            if s.path
                .extension()
                .and_then(|e| e.to_str())
                .is_some_and(|e| e.eq_ignore_ascii_case("vrt"))
            {
                return Err(corrupt(
                    path,
                    format!("source {}: nested VRTs are not supported", s.path.display()),
                ));
            }
            let h = header(&s.path, &member_options).map_err(|e| match e {
                DemError::Io { path: p, source } => DemError::Corrupt {
                    path: path.to_path_buf(),
                    reason: format!("its source {} cannot be opened: {source}", p.display()),
                },
                other => other,
            })?;
            let src = s
                .src_rect
                .unwrap_or([0.0, 0.0, h.width as f64, h.height as f64]);
            let dst = s.dst_rect.unwrap_or([0.0, 0.0, src[2], src[3]]);
            let bbox = (
                dst[0].floor().clamp(0.0, v.width as f64) as usize,
                dst[1].floor().clamp(0.0, v.height as f64) as usize,
                (dst[0] + dst[2]).ceil().clamp(0.0, v.width as f64) as usize,
                (dst[1] + dst[3]).ceil().clamp(0.0, v.height as f64) as usize,
            );
            if datum.is_none() {
                datum = h.datum.clone();
            }
            members.push(Member {
                path: s.path.clone(),
                format: h.format,
                width: h.width,
                height: h.height,
                transform: h.transform,
                crs: crs.clone(),
                place: Place::Rect {
                    src,
                    dst,
                    bilinear: s.bilinear,
                },
                nodata: s.nodata,
                scale: (s.scale, s.offset),
                bbox,
                decoded: Mutex::new(h.decoded.map(Arc::new)),
                range: Mutex::new(None),
                unit: h.unit,
                #[cfg(feature = "http")]
                remote: None,
            });
        }
        let formats: Vec<DemFormat> = members.iter().map(|m| m.format).collect();
        let format = if formats.iter().all(|&f| f == formats[0]) {
            formats[0]
        } else {
            DemFormat::GeoTiff
        };
        Ok(Source {
            label: path.display().to_string(),
            path: path.to_path_buf(),
            width: v.width,
            height: v.height,
            transform: v.transform,
            crs,
            nodata: v.nodata,
            pixel_is: PixelIs::Area,
            format,
            datum,
            vertical: None,
            members,
            options: options.clone(),
            reads: Default::default(),
            #[cfg(feature = "http")]
            traffic: None,
            remote_identity: None,
            ws_cache: None,
            ws_stats: Default::default(),
        })
    }

    /// Workspace cache hits, misses and damaged entries rebuilt so far.
    pub fn workspace_cache_stats(&self) -> (usize, usize, usize) {
        use std::sync::atomic::Ordering::Relaxed;
        (
            self.ws_stats[0].load(Relaxed),
            self.ws_stats[1].load(Relaxed),
            self.ws_stats[2].load(Relaxed),
        )
    }

    /// What identifies the source's data: every member's path, size and modification time
    /// (a COG: URL, length and validator), and the overrides.
    fn identity(&self) -> Result<String, DemError> {
        let mut s = format!(
            "crs={:?} z={:?}\n",
            self.options.crs.as_ref().map(|c| c.proj4().to_string()),
            self.options.z_unit.map(|u| u.metres())
        );
        if let Some(r) = &self.remote_identity {
            s += r;
            return Ok(s);
        }
        for m in &self.members {
            let meta = std::fs::metadata(&m.path).map_err(|e| io(&m.path, e))?;
            let t = meta
                .modified()
                .ok()
                .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
                .map_or(0, |d| d.as_nanos());
            let p = std::fs::canonicalize(&m.path).unwrap_or_else(|_| m.path.clone());
            s += &format!("{} {} {t}\n", p.display(), meta.len());
        }
        Ok(s)
    }

    /// How the source is named in messages.
    pub fn label(&self) -> &str {
        &self.label
    }

    /// The virtual raster's size.
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// The virtual raster's geotransform (pixel corners).
    pub fn transform(&self) -> GeoTransform {
        self.transform
    }

    /// The virtual raster's CRS.
    pub fn crs(&self) -> &Crs {
        &self.crs
    }

    /// The files of the source.
    pub fn members(&self) -> Vec<&Path> {
        self.members.iter().map(|m| m.path.as_path()).collect()
    }

    /// How many member reads (whole decodes or windows) were made so far.
    pub fn member_reads(&self) -> usize {
        self.reads.load(std::sync::atomic::Ordering::Relaxed)
    }

    /// The vertical unit (and datum) a single-file source states.
    pub fn vertical(&self) -> Option<&crate::dem::Vertical> {
        self.vertical.as_ref()
    }

    /// The vertical datum the first member names.
    pub fn vertical_datum(&self) -> Option<&str> {
        self.datum.as_deref()
    }

    /// A DEM with the virtual raster's georeference and `grid` as its cells (for a part, the
    /// grid of the part).
    fn dem_with(&self, grid: Grid<f32>) -> Dem {
        Dem {
            elevation: grid,
            transform: self.transform,
            crs: Some(self.crs.clone()),
            nodata: self.nodata,
            pixel_is: self.pixel_is,
            format: self.format,
            sample_type: "float32".into(),
            path: self.path.clone(),
        }
    }

    /// The cells `(c0, r0, c1, r1)` of the virtual raster (metres; nodata `NaN`), reading only
    /// the members that meet them.
    pub fn read_window(
        &self,
        (c0, r0, c1, r1): (usize, usize, usize, usize),
    ) -> Result<Grid<f32>, DemError> {
        let (c1, r1) = (c1.min(self.width), r1.min(self.height));
        if c0 >= c1 || r0 >= r1 {
            return Err(corrupt(&self.path, "empty window"));
        }
        let (ww, wh) = (c1 - c0, r1 - r0);
        if (ww as u64) * (wh as u64) > MAX_CELLS {
            return Err(DemError::TooLarge {
                path: self.path.clone(),
                width: ww as u64,
                height: wh as u64,
                limit: MAX_CELLS,
            });
        }
        let mut out = Grid::new(ww, wh, f32::NAN);
        for m in &self.members {
            let b = m.bbox;
            let (a0, b0, a1, b1) = (b.0.max(c0), b.1.max(r0), b.2.min(c1), b.3.min(r1));
            if a0 >= a1 || b0 >= b1 {
                continue;
            }
            self.paint(m, (a0, b0, a1, b1), (c0, r0), &mut out)?;
        }
        Ok(out)
    }

    /// The whole virtual raster as one DEM (bounded by [`MAX_CELLS`]).
    pub fn read_all(&self) -> Result<Dem, DemError> {
        if self.members.len() == 1
            && let Place::Rect { src, dst, .. } = &self.members[0].place
            && src == dst
            && self.members[0].scale == (1.0, 0.0)
            && self.members[0].nodata.is_none()
            && (self.members[0].width, self.members[0].height) == (self.width, self.height)
        {
            // One file: exactly what the file reader gives.
            let d = self.member_dem(&self.members[0])?;
            let mut dem = (*d).clone();
            dem.crs = Some(self.crs.clone());
            return Ok(dem);
        }
        let g = self.read_window((0, 0, self.width, self.height))?;
        Ok(self.dem_with(g))
    }

    /// A member decoded whole (cached).
    fn member_dem(&self, m: &Member) -> Result<Arc<Dem>, DemError> {
        let mut slot = m.decoded.lock().expect("member lock");
        if let Some(d) = slot.as_ref() {
            return Ok(d.clone());
        }
        self.reads
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        #[cfg(feature = "http")]
        if let Some(r) = &m.remote {
            let mut g = r
                .lock()
                .expect("remote lock")
                .read_window((0, 0, m.width, m.height))?;
            if m.unit != 1.0 {
                for z in g.data_mut() {
                    *z = (f64::from(*z) * m.unit) as f32;
                }
            }
            let mut d = self.dem_with(g);
            d.transform = m.transform;
            return Ok(Arc::new(d));
        }
        let opts = OpenOptions {
            crs: Some(m.crs.clone()),
            z_unit: self.options.z_unit,
        };
        let (d, _, _) = dem::open_full(&m.path, &opts)?;
        if (d.elevation.width(), d.elevation.height()) != (m.width, m.height) {
            return Err(corrupt(&m.path, "changed while being read"));
        }
        let d = Arc::new(d);
        // Formats without windowed reading are kept; a GeoTIFF is read by window next time.
        if m.format != DemFormat::GeoTiff {
            *slot = Some(d.clone());
        }
        Ok(d)
    }

    /// Member cells `(c0, r0, c1, r1)` (clamped), metres, nodata `NaN`.
    fn member_window(
        &self,
        m: &Member,
        w: (usize, usize, usize, usize),
    ) -> Result<(Grid<f32>, (usize, usize)), DemError> {
        let w = (
            w.0.min(m.width),
            w.1.min(m.height),
            w.2.min(m.width),
            w.3.min(m.height),
        );
        #[cfg(feature = "http")]
        if let Some(r) = &m.remote {
            self.reads
                .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            let mut g = r.lock().expect("remote lock").read_window(w)?;
            if m.unit != 1.0 {
                for z in g.data_mut() {
                    *z = (f64::from(*z) * m.unit) as f32;
                }
            }
            return Ok((g, (w.0, w.1)));
        }
        if m.format == DemFormat::GeoTiff && m.decoded.lock().expect("member lock").is_none() {
            self.reads
                .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            let mut tif = crate::dem::geotiff::open_file(&m.path)?;
            if (tif.info.width as usize, tif.info.height as usize) != (m.width, m.height) {
                return Err(corrupt(&m.path, "changed while being read"));
            }
            let mut g = tif.read_window(w)?;
            if m.unit != 1.0 {
                for z in g.data_mut() {
                    *z = (f64::from(*z) * m.unit) as f32;
                }
            }
            return Ok((g, (w.0, w.1)));
        }
        let d = self.member_dem(m)?;
        let mut data = Vec::with_capacity((w.2 - w.0) * (w.3 - w.1));
        for r in w.1..w.3 {
            data.extend_from_slice(&d.elevation.row(r)[w.0..w.2]);
        }
        Ok((
            Grid::from_vec(w.2 - w.0, w.3 - w.1, data).expect("window"),
            (w.0, w.1),
        ))
    }

    /// Paints member `m` onto the virtual cells `area` of `out` (whose cell (0, 0) is virtual
    /// `origin`).
    fn paint(
        &self,
        m: &Member,
        area: (usize, usize, usize, usize),
        origin: (usize, usize),
        out: &mut Grid<f32>,
    ) -> Result<(), DemError> {
        let (a0, b0, a1, b1) = area;
        // Member pixel position (continuous, corner convention) of a virtual cell centre.
        let warp = |c: usize, r: usize| -> (f64, f64) {
            let (x, y) = self.transform.apply(c as f64 + 0.5, r as f64 + 0.5);
            match &m.place {
                Place::Rect { src, dst, .. } => (
                    src[0] + (c as f64 + 0.5 - dst[0]) * src[2] / dst[2],
                    src[1] + (r as f64 + 0.5 - dst[1]) * src[3] / dst[3],
                ),
                Place::Warp => self
                    .crs
                    .to_lonlat(x, y)
                    .and_then(|(lo, la)| m.crs.from_lonlat(lo, la))
                    .ok()
                    .and_then(|(mx, my)| m.transform.invert(mx, my))
                    .unwrap_or((f64::NAN, f64::NAN)),
            }
        };
        let bilinear = match &m.place {
            Place::Rect { bilinear, .. } => *bilinear,
            Place::Warp => true,
        };
        // The member window the area needs.
        let mut lo = (f64::INFINITY, f64::INFINITY);
        let mut hi = (f64::NEG_INFINITY, f64::NEG_INFINITY);
        let mut see = |p: (f64, f64)| {
            if p.0.is_finite() && p.1.is_finite() {
                lo = (lo.0.min(p.0), lo.1.min(p.1));
                hi = (hi.0.max(p.0), hi.1.max(p.1));
            }
        };
        let steps = 16usize;
        for k in 0..=steps {
            let c = a0 + (a1 - 1 - a0) * k / steps;
            let r = b0 + (b1 - 1 - b0) * k / steps;
            see(warp(c, b0));
            see(warp(c, b1 - 1));
            see(warp(a0, r));
            see(warp(a1 - 1, r));
        }
        if !lo.0.is_finite() {
            return Ok(());
        }
        let mw = (
            (lo.0 - 2.0).floor().clamp(0.0, m.width as f64) as usize,
            (lo.1 - 2.0).floor().clamp(0.0, m.height as f64) as usize,
            (hi.0 + 2.0).ceil().clamp(0.0, m.width as f64) as usize,
            (hi.1 + 2.0).ceil().clamp(0.0, m.height as f64) as usize,
        );
        if mw.0 >= mw.2 || mw.1 >= mw.3 {
            return Ok(());
        }
        let (g, (gx, gy)) = self.member_window(m, mw)?;
        let (gw, gh) = (g.width(), g.height());
        let nd = m.nodata;
        let (k, off) = m.scale;
        let value = |v: f32| -> f32 {
            if v.is_nan() || nd.is_some_and(|n| f64::from(v) == n) {
                f32::NAN
            } else if k == 1.0 && off == 0.0 {
                v
            } else {
                (f64::from(v) * k + off) as f32
            }
        };
        let at = |c: isize, r: isize| -> f32 {
            let (c, r) = (c - gx as isize, r - gy as isize);
            if c < 0 || r < 0 || c >= gw as isize || r >= gh as isize {
                f32::NAN
            } else {
                value(*g.at(c as usize, r as usize))
            }
        };
        for r in b0..b1 {
            for c in a0..a1 {
                let (px, py) = warp(c, r);
                if !(px.is_finite() && py.is_finite()) {
                    continue;
                }
                if px < 0.0 || py < 0.0 || px > m.width as f64 || py > m.height as f64 {
                    continue;
                }
                let v = if bilinear {
                    // Sample centres at +0.5; within half a pixel of the edge, the edge sample.
                    let fx = (px - 0.5).clamp(0.0, (m.width - 1) as f64);
                    let fy = (py - 0.5).clamp(0.0, (m.height - 1) as f64);
                    let (i, j) = (fx.floor() as isize, fy.floor() as isize);
                    let (u, w) = (fx - i as f64, fy - j as f64);
                    let i1 = (i + 1).min(m.width as isize - 1);
                    let j1 = (j + 1).min(m.height as isize - 1);
                    let (z00, z10, z01, z11) = (at(i, j), at(i1, j), at(i, j1), at(i1, j1));
                    if z00.is_nan() || z10.is_nan() || z01.is_nan() || z11.is_nan() {
                        f32::NAN
                    } else {
                        let (z00, z10, z01, z11) = (
                            f64::from(z00),
                            f64::from(z10),
                            f64::from(z01),
                            f64::from(z11),
                        );
                        ((1.0 - w) * ((1.0 - u) * z00 + u * z10) + w * ((1.0 - u) * z01 + u * z11))
                            as f32
                    }
                } else {
                    let (i, j) = (px.floor() as isize, py.floor() as isize);
                    at(i.min(m.width as isize - 1), j.min(m.height as isize - 1))
                };
                if !v.is_nan() {
                    *out.at_mut(c - origin.0, r - origin.1) = v;
                }
            }
        }
        Ok(())
    }

    /// The range of the plausible values of every member (each read once; see the module
    /// docs).
    pub fn reference_range(&self) -> Result<Option<(f64, f64)>, DemError> {
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        for m in &self.members {
            let known = *m.range.lock().expect("range lock");
            let exact = matches!(&m.place, Place::Rect { src, dst, .. }
                if src[0] == 0.0 && src[1] == 0.0 && src[2] == m.width as f64
                    && src[3] == m.height as f64 && dst[2] == src[2] && dst[3] == src[3]
                    && dst[0].fract() == 0.0 && dst[1].fract() == 0.0)
                && m.scale == (1.0, 0.0)
                && m.nodata.is_none()
                && m.bbox.2 - m.bbox.0 == m.width
                && m.bbox.3 - m.bbox.1 == m.height;
            let r = match known {
                Some(r) => r,
                None if exact => {
                    // Sample for sample on the virtual raster: the member's own values.
                    let d = self.member_dem(m)?;
                    let mut r = None::<(f32, f32)>;
                    for &v in d.elevation.data() {
                        if is_plausible(v) {
                            r = Some(match r {
                                None => (v, v),
                                Some((a, z)) => (a.min(v), z.max(v)),
                            });
                        }
                    }
                    if self.members.len() == 1 {
                        // One file: keep it decoded for the windows that follow.
                        *m.decoded.lock().expect("member lock") = Some(d);
                    }
                    *m.range.lock().expect("range lock") = Some(r);
                    r
                }
                None => {
                    // The member's contribution: its cells painted alone.
                    let b = m.bbox;
                    let mut r = None::<(f32, f32)>;
                    if b.0 < b.2 && b.1 < b.3 {
                        // Row bands keep the buffer small.
                        let band = (MAX_CELLS as usize / 16 / (b.2 - b.0)).max(1);
                        let mut y = b.1;
                        while y < b.3 {
                            let y1 = (y + band).min(b.3);
                            let mut g = Grid::new(b.2 - b.0, y1 - y, f32::NAN);
                            self.paint(m, (b.0, y, b.2, y1), (b.0, y), &mut g)?;
                            for &v in g.data() {
                                if is_plausible(v) {
                                    r = Some(match r {
                                        None => (v, v),
                                        Some((a, z)) => (a.min(v), z.max(v)),
                                    });
                                }
                            }
                            y = y1;
                        }
                    }
                    *m.range.lock().expect("range lock") = Some(r);
                    r
                }
            };
            if let Some((a, z)) = r {
                lo = lo.min(a);
                hi = hi.max(z);
            }
        }
        Ok((lo <= hi).then(|| (f64::from(lo), f64::from(hi))))
    }

    /// The workspace grid of the whole source ([`Terrain::frame_of`]), from the headers alone.
    pub fn frame(&self, params: &TerrainParams) -> Result<Frame, TerrainError> {
        Terrain::frame_of_part(
            &self.dem_with(Grid::new(2, 2, f32::NAN)),
            (self.width, self.height),
            params,
        )
    }

    /// The whole workspace ([`Terrain::from_dem`]) of the source.
    pub fn terrain(
        &self,
        params: &TerrainParams,
        progress: &mut dyn Progress,
    ) -> Result<Terrain, SourceError> {
        let dem = self.read_all()?;
        let mut t = Terrain::from_dem(&dem, params, progress)?;
        if let Some(d) = &self.datum {
            t.vertical_datum = Some(d.clone());
        }
        Ok(t)
    }

    /// A window of the workspace ([`Terrain::from_dem_window`]), reading only the part of the
    /// source it needs; cell for cell equal to the window of the whole source's workspace.
    pub fn terrain_window(
        &self,
        params: &TerrainParams,
        window: CellWindow,
        progress: &mut dyn Progress,
    ) -> Result<Terrain, SourceError> {
        let header = self.dem_with(Grid::new(2, 2, f32::NAN));
        let full = (self.width, self.height);
        let need = Terrain::need_of(&header, full, params, window)?;
        let reference = self.reference_range()?;
        let mut margin = params.nodata.max_fill_cells + 4;
        loop {
            let r = (
                need.0.saturating_sub(margin),
                need.1.saturating_sub(margin),
                (need.2 + margin).min(self.width),
                (need.3 + margin).min(self.height),
            );
            let grid = self.read_window(r)?;
            let dem = self.dem_with(grid);
            let part = Part {
                offset: (r.0, r.1),
                full,
                reference,
                short: std::cell::Cell::new(false),
            };
            match Terrain::from_part(&dem, &part, params, Some(window), progress) {
                Err(_)
                    if part.short.get() && (r.0 > 0 || r.1 > 0 || r.2 < full.0 || r.3 < full.1) =>
                {
                    margin = margin * 2 + 8;
                }
                Err(e) => return Err(e.into()),
                Ok(mut t) => {
                    if let Some(d) = &self.datum {
                        t.vertical_datum = Some(d.clone());
                    }
                    return Ok(t);
                }
            }
        }
    }
}

/// Errors of building a workspace from a [`Source`].
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    /// Reading the source failed (the message names the file).
    #[error(transparent)]
    Dem(#[from] DemError),
    /// Building the workspace failed.
    #[error(transparent)]
    Terrain(#[from] TerrainError),
}

impl crate::terrain::corridor::WindowSource for Source {
    fn frame(&self, params: &TerrainParams) -> Result<Frame, TerrainError> {
        Source::frame(self, params)
    }

    fn window(
        &self,
        params: &TerrainParams,
        window: CellWindow,
        progress: &mut dyn Progress,
    ) -> Result<Terrain, crate::terrain::corridor::CorridorError> {
        self.terrain_window(params, window, progress)
            .map_err(|e| match e {
                SourceError::Dem(d) => d.into(),
                SourceError::Terrain(t) => t.into(),
            })
    }

    fn derived_cache(&self) -> Option<(std::path::PathBuf, String)> {
        let root = self.ws_cache.as_ref()?.dir().parent()?.to_path_buf();
        Some((root.join("masks"), self.identity().ok()?))
    }

    fn window_and_valleys(
        &self,
        params: &TerrainParams,
        window: CellWindow,
        valley: &crate::valley::ValleyParams,
        progress: &mut dyn Progress,
    ) -> Result<(Terrain, crate::valley::ValleyMap), crate::terrain::corridor::CorridorError> {
        use std::sync::atomic::Ordering::Relaxed;
        let build = |progress: &mut dyn Progress| {
            let t = crate::terrain::corridor::WindowSource::window(self, params, window, progress)?;
            let v = crate::valley::detect(&t, valley, progress)?;
            Ok::<_, crate::terrain::corridor::CorridorError>((t, v))
        };
        let Some(cache) = &self.ws_cache else {
            return build(progress);
        };
        let key = format!(
            "thalweg {} workspace v1\n{}{}\n{:?}\n{}",
            env!("CARGO_PKG_VERSION"),
            self.identity()?,
            serde_json::to_string(params).unwrap_or_default(),
            window,
            serde_json::to_string(valley).unwrap_or_default()
        );
        progress.start("workspace cache", 0);
        let (hit, how) = cache.load(&key, &self.crs);
        progress.finish();
        if let Some(v) = hit {
            self.ws_stats[0].fetch_add(1, Relaxed);
            progress.note(&format!(
                "workspace and valley map of the {}x{} corridor from the cache ({})",
                v.0.width(),
                v.0.height(),
                cache.dir().display()
            ));
            return Ok(v);
        }
        self.ws_stats[if how == cache::Lookup::Rebuilt { 2 } else { 1 }].fetch_add(1, Relaxed);
        let (mut t, v) = build(progress)?;
        // The stored entry and a later hit carry what this build has.
        if let Some(d) = &self.datum {
            t.vertical_datum = Some(d.clone());
        }
        let _ = cache.store(&key, &t, &v);
        Ok((t, v))
    }
}
