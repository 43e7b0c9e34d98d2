//! Sources: a real tile cut into pieces with the repository's own GeoTIFF writer, read back as a
//! folder, as a VRT of the pieces (written here in `gdalbuildvrt`'s format, and by
//! `gdalbuildvrt` itself when it is installed) and as the original file, gives the same
//! workspace and the same route; adjacent SRTM tiles share their edge samples; bad sources
//! fail naming the file.

use std::path::{Path, PathBuf};

use thalweg::dem::{self, Dem};
use thalweg::grid::{Crs, GeoTransform, Grid};
use thalweg::plan::hybrid_astar::{GuideParams, Quality};
use thalweg::plan::{CostWeights, HybridAStar, Planner, Problem};
use thalweg::progress::NoProgress;
use thalweg::source::{Source, vrt};
use thalweg::terrain::corridor::{self, CorridorParams};
use thalweg::terrain::{Terrain, TerrainParams};
use thalweg::valley::ValleyParams;

use super::common;

/// Start and goal (lat, lon) on S33W070, ~17 km apart, both in its south-east quarter.
const FROM: (f64, f64) = (-32.80, -69.40);
const TO: (f64, f64) = (-32.90, -69.25);

/// `dem` cut into pieces under `dir/pieces` ([`cut`]) and the VRT `gdalbuildvrt` would write
/// for them, `dir/pieces.vrt` (EPSG:4326, nodata −32768): the pieces and the VRT's path.
pub(crate) fn pieces_and_vrt(
    dem: &Dem,
    n: usize,
    dir: &Path,
) -> (Vec<(PathBuf, [usize; 4])>, PathBuf) {
    let pieces = cut(dem, n, &dir.join("pieces"));
    let sources: Vec<(String, bool, [usize; 4], [usize; 4])> = pieces
        .iter()
        .map(|(p, [c0, r0, w, h])| {
            (
                format!("pieces/{}", p.file_name().unwrap().to_string_lossy()),
                true,
                [0, 0, *w, *h],
                [*c0, *r0, *w, *h],
            )
        })
        .collect();
    let xml = vrt::to_xml(
        dem.elevation.width(),
        dem.elevation.height(),
        &dem.transform,
        Some(4326),
        Some(-32768.0),
        &sources,
    );
    let vrt_path = dir.join("pieces.vrt");
    std::fs::write(&vrt_path, xml).unwrap();
    (pieces, vrt_path)
}

/// Writes `dem` as a COG (128-pixel tiles, nodata −32768) with the repository's own writer.
pub(crate) fn write_cog_of(dem: &Dem, cog: &Path) {
    thalweg::source::cog::write_cog(
        cog,
        &dem.elevation,
        &dem.transform,
        dem.crs.as_ref(),
        Some(-32768.0),
        128,
    )
    .unwrap();
}

/// Cuts `dem` into `n x n` GeoTIFF pieces whose edge rows and columns are shared with their
/// neighbours (as adjacent SRTM tiles share theirs); returns the pieces' paths with their
/// `(c0, r0, w, h)`.
pub(crate) fn cut(dem: &Dem, n: usize, dir: &Path) -> Vec<(PathBuf, [usize; 4])> {
    std::fs::create_dir_all(dir).unwrap();
    let (w, h) = (dem.elevation.width(), dem.elevation.height());
    let edges = |len: usize| -> Vec<usize> { (0..=n).map(|k| k * (len - 1) / n).collect() };
    let (xs, ys) = (edges(w), edges(h));
    let t = dem.transform.0;
    let mut out = Vec::new();
    for j in 0..n {
        for i in 0..n {
            let (c0, r0) = (xs[i], ys[j]);
            let (c1, r1) = (
                if i + 1 == n { w } else { xs[i + 1] + 1 },
                if j + 1 == n { h } else { ys[j + 1] + 1 },
            );
            let g = Grid::from_fn(c1 - c0, r1 - r0, |c, r| *dem.elevation.at(c0 + c, r0 + r));
            let pt = GeoTransform::north_up(
                t[0] + c0 as f64 * t[1],
                t[3] + r0 as f64 * t[5],
                t[1],
                -t[5],
            );
            let p = dir.join(format!("piece_{j}_{i}.tif"));
            dem::write_geotiff(&p, &g, &pt, dem.crs.as_ref(), Some(-32768.0)).unwrap();
            out.push((p, [c0, r0, c1 - c0, r1 - r0]));
        }
    }
    out
}

fn same_grid(a: &Terrain, b: &Terrain, what: &str) {
    assert_eq!(
        (a.width(), a.height()),
        (b.width(), b.height()),
        "{what}: size"
    );
    assert_eq!(a.origin(), b.origin(), "{what}: origin");
    assert_eq!(
        a.reference_range(),
        b.reference_range(),
        "{what}: reference range"
    );
    for (i, (x, y)) in a
        .elevation()
        .data()
        .iter()
        .zip(b.elevation().data())
        .enumerate()
    {
        assert!(x.to_bits() == y.to_bits(), "{what}: cell {i}: {x} vs {y}");
    }
}

fn plan(source: &Source) -> (Terrain, thalweg::plan::Route, usize) {
    let planner = HybridAStar::with_quality(Quality::Fast);
    let params = TerrainParams::default();
    let out = corridor::plan(
        source,
        &params,
        FROM,
        TO,
        &CorridorParams::default(),
        // A local detector, so that the corridor is a corridor (see regions.rs).
        &ValleyParams {
            method: thalweg::valley::Method::Curvature,
            ..ValleyParams::default()
        },
        &CostWeights::default(),
        GuideParams::default().block_m,
        &mut NoProgress,
        &mut |t, v, p| {
            let s = t.from_latlon(FROM.0, FROM.1).unwrap();
            let g = t.from_latlon(TO.0, TO.1).unwrap();
            planner.plan(&Problem::new(t, v, s, g), p)
        },
    )
    .expect("corridor");
    let route = out.result.expect("route");
    (out.terrain, route, out.grown)
}

#[test]
fn pieces_folder_vrt_and_file_give_one_workspace_and_route() {
    let Some(path) = common::dem("S33W070.hgt") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let dem = dem::open(&path).unwrap();
    let (pieces, vrt_path) = pieces_and_vrt(&dem, 3, tmp.path());

    let opts = dem::OpenOptions::default();
    let file = Source::open(std::slice::from_ref(&path), &opts).unwrap();
    let folder = Source::open(&[tmp.path().join("pieces")], &opts).unwrap();
    let vrt = Source::open(std::slice::from_ref(&vrt_path), &opts).unwrap();
    let files: Vec<PathBuf> = pieces.iter().map(|(p, _)| p.clone()).collect();
    let list = Source::open(&files, &opts).unwrap();
    assert_eq!(folder.members().len(), 9);
    for s in [&folder, &vrt, &list] {
        assert_eq!(s.size(), file.size(), "{}", s.label());
        assert_eq!(s.transform(), file.transform(), "{}", s.label());
    }
    // The whole virtual raster equals the file, sample for sample (the shared edges agree).
    let whole = file.read_window((0, 0, 1201, 1201)).unwrap();
    for s in [&folder, &vrt] {
        let g = s.read_window((0, 0, 1201, 1201)).unwrap();
        assert!(
            g.data()
                .iter()
                .zip(whole.data())
                .all(|(a, b)| a.to_bits() == b.to_bits()),
            "{}",
            s.label()
        );
    }
    // The same workspace window, the same route.
    let (ft, fr, _) = plan(&file);
    let fresh = Source::open(&[tmp.path().join("pieces")], &opts).unwrap();
    let (dt, dr, _) = plan(&fresh);
    let (vt, vr, _) = plan(&vrt);
    same_grid(&ft, &dt, "folder");
    same_grid(&ft, &vt, "vrt");
    for (r, what) in [(&dr, "folder"), (&vr, "vrt")] {
        assert_eq!(r.samples.len(), fr.samples.len(), "{what}: samples");
        assert_eq!(r.stats.expanded, fr.stats.expanded, "{what}: expansions");
        for (a, b) in r.samples.iter().zip(&fr.samples) {
            assert_eq!((a.x, a.y, a.z), (b.x, b.y, b.z), "{what}: route");
        }
    }
    // The corridor (south-east quarter) needs only some of the nine pieces' pixels; the
    // reference range reads each piece once, the corridor's window the pieces it meets.
    assert!(
        fresh.member_reads() < 2 * 9,
        "{} member reads",
        fresh.member_reads()
    );
}

/// Writes an SRTM `.hgt` (big-endian int16, void -32768).
fn write_hgt(path: &Path, g: &Grid<f32>) {
    let mut b = Vec::with_capacity(g.len() * 2);
    for &v in g.data() {
        let i = if v.is_nan() { -32768i16 } else { v as i16 };
        b.extend_from_slice(&i.to_be_bytes());
    }
    std::fs::write(path, b).unwrap();
}

#[test]
fn adjacent_srtm_tiles_share_edges_and_a_route_crosses_them() {
    let Some(path) = common::dem("S33W070.hgt") else {
        return;
    };
    let dem = dem::open(&path).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("tiles");
    std::fs::create_dir_all(&dir).unwrap();
    // The real tile, and as its eastern neighbour the same terrain mirrored east-west: its
    // western edge column is the real tile's eastern one, as for two real adjacent tiles.
    write_hgt(&dir.join("S33W070.hgt"), &dem.elevation);
    let n = dem.elevation.width();
    let mirrored = Grid::from_fn(n, n, |c, r| *dem.elevation.at(n - 1 - c, r));
    write_hgt(&dir.join("S33W069.hgt"), &mirrored);
    let s = Source::open(std::slice::from_ref(&dir), &dem::OpenOptions::default()).unwrap();
    assert_eq!(s.size(), (2 * n - 1, n), "the shared column is one column");
    let g = s.read_window((n - 2, 0, n + 1, n)).unwrap();
    for r in 0..n {
        let e = *dem.elevation.at(n - 1, r);
        let v = *g.at(1, r);
        assert!(e.to_bits() == v.to_bits(), "row {r}: {e} vs {v}");
        assert_eq!(g.at(0, r).to_bits(), dem.elevation.at(n - 2, r).to_bits());
    }
    // Start on one tile, goal on the other, through the command line.
    let out = tmp.path().join("route.geojson");
    let st = common::thalweg()
        .args(["plan"])
        .arg(&dir)
        .args([
            "--from",
            "-32.5,-69.1",
            "--to",
            "-32.55,-68.9",
            "--quality",
            "fast",
            "-o",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    assert!(out.is_file());
}

#[test]
fn bad_sources_fail_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let empty = tmp.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    std::fs::write(empty.join("notes.txt"), "no DEM here").unwrap();
    let run = |input: &Path| {
        let st = common::thalweg()
            .args(["plan"])
            .arg(input)
            .args(["--from", "-32.5,-69.1", "--to", "-32.55,-68.9", "-o"])
            .arg(tmp.path().join("r.geojson"))
            .output()
            .unwrap();
        (
            st.status.code(),
            String::from_utf8_lossy(&st.stderr).into_owned(),
        )
    };
    let (code, err) = run(&empty);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("empty") && err.contains("no DEM"), "{err}");

    let v = tmp.path().join("m.vrt");
    let t = GeoTransform::north_up(-70.0, -32.0, 1.0 / 1200.0, 1.0 / 1200.0);
    std::fs::write(
        &v,
        vrt::to_xml(
            10,
            10,
            &t,
            Some(4326),
            None,
            &[("gone.tif".into(), true, [0, 0, 10, 10], [0, 0, 10, 10])],
        ),
    )
    .unwrap();
    let (code, err) = run(&v);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("gone.tif") && err.contains("m.vrt"), "{err}");

    // A member without a CRS cannot be placed: named.
    let dir = tmp.path().join("mixed");
    std::fs::create_dir_all(&dir).unwrap();
    let g = Grid::from_fn(20, 20, |c, r| (c + r) as f32 * 10.0 + 500.0);
    dem::write_geotiff(&dir.join("a.tif"), &g, &t, Some(&Crs::wgs84()), None).unwrap();
    let t2 = GeoTransform::north_up(-70.0 + 20.0 / 1200.0, -32.0, 1.0 / 1200.0, 1.0 / 1200.0);
    dem::write_geotiff(&dir.join("b.tif"), &g, &t2, None, None).unwrap();
    let (code, err) = run(&dir);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("b.tif") && err.contains("CRS"), "{err}");
}

#[test]
fn a_vrt_made_by_gdalbuildvrt_reads_as_the_file() {
    let Some(path) = common::dem("S33W070.hgt") else {
        return;
    };
    let have = std::process::Command::new("gdalbuildvrt")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !have {
        if std::env::var("CI").is_ok_and(|v| v == "true") {
            panic!("gdalbuildvrt is missing under CI=true (.ci/run installs gdal-bin)");
        }
        eprintln!("skipping: gdalbuildvrt is not installed");
        return;
    }
    let dem = dem::open(&path).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let pieces = cut(&dem, 2, &tmp.path().join("p"));
    let v = tmp.path().join("gdal.vrt");
    let st = std::process::Command::new("gdalbuildvrt")
        .arg("-q")
        .arg(&v)
        .args(pieces.iter().map(|(p, _)| p.as_os_str()))
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let s = Source::open(std::slice::from_ref(&v), &dem::OpenOptions::default()).unwrap();
    assert_eq!(s.size(), (1201, 1201));
    let t = s.transform().0;
    for (a, b) in t.iter().zip(dem.transform.0.iter()) {
        assert!((a - b).abs() < 1e-12, "{t:?} vs {:?}", dem.transform.0);
    }
    let g = s.read_window((0, 0, 1201, 1201)).unwrap();
    assert!(
        g.data()
            .iter()
            .zip(dem.elevation.data())
            .all(|(a, b)| a.to_bits() == b.to_bits())
    );
}

/// A small HTTP/1.1 server on 127.0.0.1 serving one file with range requests (one request per
/// connection), counting the requests; stops when dropped.
pub(crate) struct RangeServer {
    addr: std::net::SocketAddr,
    hits: std::sync::Arc<std::sync::atomic::AtomicUsize>,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
}

impl RangeServer {
    pub(crate) fn start(body: Vec<u8>) -> RangeServer {
        use std::io::{BufRead, BufReader, Write};
        use std::sync::atomic::Ordering;
        let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = listener.local_addr().unwrap();
        let hits = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let (h, s) = (hits.clone(), stop.clone());
        let body = std::sync::Arc::new(body);
        std::thread::spawn(move || {
            for conn in listener.incoming() {
                if s.load(Ordering::Relaxed) {
                    break;
                }
                let Ok(mut conn) = conn else { continue };
                let body = body.clone();
                let h = h.clone();
                std::thread::spawn(move || {
                    let mut reader = BufReader::new(conn.try_clone().unwrap());
                    let mut range = None;
                    let mut first = String::new();
                    if reader.read_line(&mut first).is_err() {
                        return;
                    }
                    loop {
                        let mut line = String::new();
                        if reader.read_line(&mut line).unwrap_or(0) == 0 || line == "\r\n" {
                            break;
                        }
                        let l = line.to_ascii_lowercase();
                        if let Some(v) = l.strip_prefix("range: bytes=") {
                            let (a, b) = v.trim().split_once('-').unwrap();
                            range =
                                Some((a.parse::<usize>().unwrap(), b.parse::<usize>().unwrap()));
                        }
                    }
                    h.fetch_add(1, Ordering::Relaxed);
                    if !first.starts_with("GET /cog.tif ") {
                        let _ = conn.write_all(
                            b"HTTP/1.1 404 Not Found\r\nContent-Length: 0\r\nConnection: close\r\n\r\n",
                        );
                        return;
                    }
                    let n = body.len();
                    let (a, b) = range.unwrap_or((0, n - 1));
                    let b = b.min(n - 1);
                    let head = format!(
                        "HTTP/1.1 206 Partial Content\r\nContent-Range: bytes {a}-{b}/{n}\r\nContent-Length: {}\r\nETag: \"v1\"\r\nConnection: close\r\n\r\n",
                        b + 1 - a
                    );
                    let _ = conn.write_all(head.as_bytes());
                    let _ = conn.write_all(&body[a..=b]);
                });
            }
        });
        RangeServer { addr, hits, stop }
    }

    pub(crate) fn url(&self, name: &str) -> PathBuf {
        PathBuf::from(format!("http://{}/{name}", self.addr))
    }

    pub(crate) fn hits(&self) -> usize {
        self.hits.load(std::sync::atomic::Ordering::Relaxed)
    }
}

impl Drop for RangeServer {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        let _ = std::net::TcpStream::connect(self.addr);
    }
}

#[test]
fn a_cog_over_http_plans_as_the_file_fetching_only_its_tiles() {
    let Some(path) = common::dem("S33W070.hgt") else {
        return;
    };
    let dem = dem::open(&path).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let cog = tmp.path().join("cog.tif");
    write_cog_of(&dem, &cog);
    let bytes = std::fs::read(&cog).unwrap();
    let tiles = 1201usize.div_ceil(128).pow(2);
    let server = RangeServer::start(bytes.clone());
    let file = Source::open(std::slice::from_ref(&path), &dem::OpenOptions::default()).unwrap();
    let cache = tmp.path().join("cache");
    let opts = thalweg::source::SourceOptions {
        cache_dir: Some(cache.clone()),
        http_timeout_s: 20.0,
    };
    let remote = Source::open_with(
        &[server.url("cog.tif")],
        &dem::OpenOptions::default(),
        &opts,
    )
    .unwrap();
    assert_eq!(remote.size(), file.size());
    assert_eq!(remote.transform(), file.transform());
    let (ft, fr, _) = plan(&file);
    let (rt, rr, _) = plan(&remote);
    same_grid(&ft, &rt, "cog");
    assert_eq!(rr.samples.len(), fr.samples.len());
    for (a, b) in rr.samples.iter().zip(&fr.samples) {
        assert_eq!((a.x, a.y, a.z), (b.x, b.y, b.z), "cog route");
    }
    let (requests, got, _) = remote.http_traffic().unwrap();
    assert_eq!(requests, server.hits());
    assert!(
        requests < tiles && (got as usize) < bytes.len() / 2,
        "{requests} requests for {tiles} tiles, {got} of {} bytes",
        bytes.len()
    );
    // Again, from the tile cache: only the first request (which validates the cache key).
    // (The workspace cache would serve the whole corridor: cleared to exercise the tiles.)
    let _ = std::fs::remove_dir_all(cache.join("workspaces"));
    let before = server.hits();
    let again = Source::open_with(
        &[server.url("cog.tif")],
        &dem::OpenOptions::default(),
        &opts,
    )
    .unwrap();
    let (at, _, _) = plan(&again);
    same_grid(&ft, &at, "cached cog");
    let (requests, _, hits) = again.http_traffic().unwrap();
    assert_eq!(server.hits() - before, requests);
    assert_eq!(requests, 1, "{requests} requests with a warm cache");
    assert!(hits > 0);
    // A damaged cache tile is detected and fetched again.
    let dir = std::fs::read_dir(cache.join("cog"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let tile = std::fs::read_dir(&dir)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let mut b = std::fs::read(&tile).unwrap();
    let mid = b.len() / 2;
    b[mid] ^= 0xff;
    std::fs::write(&tile, &b).unwrap();
    let _ = std::fs::remove_dir_all(cache.join("workspaces"));
    let third = Source::open_with(
        &[server.url("cog.tif")],
        &dem::OpenOptions::default(),
        &opts,
    )
    .unwrap();
    let (tt, _, _) = plan(&third);
    same_grid(&ft, &tt, "repaired cache");
    assert!(third.http_traffic().unwrap().0 >= 2);
    // Errors name the URL.
    let e = Source::open_with(
        &[server.url("missing.tif")],
        &dem::OpenOptions::default(),
        &opts,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("missing.tif") && e.contains("404"), "{e}");
    let st = common::thalweg()
        .args(["plan"])
        .arg(server.url("cog.tif"))
        .args([
            "--from",
            "-32.80,-69.40",
            "--to",
            "-32.90,-69.25",
            "--quality",
            "fast",
            "--no-cache",
            "-o",
        ])
        .arg(tmp.path().join("r.geojson"))
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
}

#[test]
fn a_second_plan_is_served_from_the_workspace_cache_and_damage_is_rebuilt() {
    let Some(path) = common::dem("S33W070.hgt") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    // A private copy, so its modification time can be changed.
    let file = tmp.path().join("S33W070.hgt");
    std::fs::copy(&path, &file).unwrap();
    let opts = thalweg::source::SourceOptions {
        cache_dir: Some(tmp.path().join("cache")),
        ..Default::default()
    };
    let open = || {
        Source::open_with(
            std::slice::from_ref(&file),
            &dem::OpenOptions::default(),
            &opts,
        )
        .unwrap()
    };
    let first = open();
    let (t1, r1, _) = plan(&first);
    assert_eq!(first.workspace_cache_stats(), (0, 1, 0));
    let second = open();
    let (t2, r2, _) = plan(&second);
    assert_eq!(second.workspace_cache_stats(), (1, 0, 0));
    assert_eq!(second.member_reads(), 0, "a cached plan reads no DEM");
    same_grid(&t1, &t2, "cached");
    assert_eq!(t1.nodata, t2.nodata);
    assert_eq!(t1.envelope, t2.envelope);
    assert_eq!(t1.vertical_datum, t2.vertical_datum);
    assert_eq!(r1.samples.len(), r2.samples.len());
    assert_eq!(r1.stats.expanded, r2.stats.expanded);
    for (a, b) in r1.samples.iter().zip(&r2.samples) {
        assert_eq!((a.x, a.y, a.z), (b.x, b.y, b.z), "cached route");
    }
    // Source heights survive the cache (the flyability check uses them).
    let (x, y) = (r1.samples[3].x, r1.samples[3].y);
    assert_eq!(t1.source_elevation_at(x, y), t2.source_elevation_at(x, y));
    assert!(t2.source().is_some());
    // A damaged entry (one byte flipped, or truncated) is detected and rebuilt.
    let entry = std::fs::read_dir(tmp.path().join("cache/workspaces"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let mut b = std::fs::read(&entry).unwrap();
    let mid = b.len() / 3;
    b[mid] ^= 0x40;
    std::fs::write(&entry, &b).unwrap();
    let third = open();
    let (t3, _, _) = plan(&third);
    assert_eq!(third.workspace_cache_stats(), (0, 0, 1));
    same_grid(&t1, &t3, "rebuilt");
    let b = std::fs::read(&entry).unwrap();
    std::fs::write(&entry, &b[..b.len() - 100]).unwrap();
    let fourth = open();
    plan(&fourth);
    assert_eq!(fourth.workspace_cache_stats(), (0, 0, 1));
    // A changed source (new modification time) is a miss, not a stale hit.
    let f = std::fs::File::options().append(true).open(&file).unwrap();
    f.set_modified(std::time::SystemTime::now() + std::time::Duration::from_secs(5))
        .unwrap();
    drop(f);
    let fifth = open();
    plan(&fifth);
    assert_eq!(fifth.workspace_cache_stats(), (0, 1, 0));
}

#[test]
fn info_describes_a_vrt_a_folder_several_files_and_a_cog_as_the_file() {
    let Some(path) = common::dem("S33W070.hgt") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let dem = dem::open(&path).unwrap();
    let (pieces, vrt_path) = pieces_and_vrt(&dem, 2, tmp.path());
    let cog = tmp.path().join("cog.tif");
    write_cog_of(&dem, &cog);
    let server = RangeServer::start(std::fs::read(&cog).unwrap());
    let info = |inputs: &[PathBuf]| -> serde_json::Value {
        let out = common::thalweg()
            .arg("info")
            .args(inputs)
            .args(["--json", "--no-cache"])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{inputs:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let file = info(std::slice::from_ref(&path));
    assert!(file.get("members").is_none(), "{file}");
    let files: Vec<PathBuf> = pieces.iter().map(|(p, _)| p.clone()).collect();
    for (inputs, kind, members) in [
        (vec![vrt_path.clone()], "vrt", 4),
        (vec![tmp.path().join("pieces")], "mosaic", 4),
        (files, "mosaic", 4),
        (vec![server.url("cog.tif")], "cog", 1),
    ] {
        let j = info(&inputs);
        assert_eq!(j["kind"], kind, "{j}");
        assert_eq!(j["members"].as_array().unwrap().len(), members, "{j}");
        for k in [
            "width",
            "height",
            "geotransform",
            "crs",
            "valid_cells",
            "nodata_cells",
            "min_m",
            "max_m",
            "mean_m",
            "bounds_lonlat_deg",
        ] {
            assert_eq!(j[k], file[k], "{kind} {inputs:?}: {k}");
        }
    }
    // The text form names the members.
    let out = common::thalweg()
        .arg("info")
        .arg(&vrt_path)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("vrt of 4 member(s)") && text.contains("piece_0_0.tif"),
        "{text}"
    );
}
